//! N independent agents (`method: independent`): the population loop with
//! no cross-agent term and no population step — each agent trains for
//! quality only (λ = 0). Every hook is the trait's default.

use super::PopulationMethod;

pub struct Independent;

impl PopulationMethod for Independent {}
