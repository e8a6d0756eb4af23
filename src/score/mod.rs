//! The archive of evaluated checkpoints and the QSD score over it (paper eq. 1,
//! appendix C.3), with the Figure-1-style plot.

mod archive;
mod map;
mod plot;
mod qsd;
mod runs;
mod table;

pub use archive::{read, rewrite, write_atomic, Archive, ArchiveError, ArchiveWriter, Record};
pub use map::{render_map, MapPanel};
pub use plot::{render_curves, render_svg, Curve};
pub use qsd::{
    boundaries, interval_of, score, up_the_range, IntervalScore, ParamError, QsdScore, Reduce,
    ScoreParams,
};
pub use runs::{
    read_quality, read_run, steps_to_reach, QualityPoint, Run, RunError, CROSS_EVAL_MARKER,
};
pub use table::{by_method, select_bds, IntervalStat, MethodRow, RunScore, Stat, StepStat};
