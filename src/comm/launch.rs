//! Was this process started by an MPI launcher, and as one of how many ranks?
//! Read from the launchers' environment variables before MPI is touched, so
//! that a plain `qsd train` never initializes MPI, and a binary built without
//! the feature can still tell that it was started under `mpirun`.

/// How this process was started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Launch {
    /// No launcher: one process.
    Alone,
    /// One of this many ranks.
    Ranks(usize),
}

/// The variables that carry the number of ranks: OpenMPI's `mpirun`,
/// MPICH/Hydra and Slurm's PMI-2 (`srun --mpi=pmi2`), then Slurm's own task
/// count, read only when a PMIx launch (`srun --mpi=pmix`) is seen.
const SIZE_VARS: [&str; 2] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"];

impl Launch {
    /// From this process's environment.
    pub fn from_env() -> Launch {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// From a variable lookup (tests pass their own).
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Launch {
        let size = |k: &str| get(k).and_then(|v| v.trim().parse::<usize>().ok());
        if let Some(n) = SIZE_VARS.iter().find_map(|k| size(k)) {
            return Launch::Ranks(n);
        }
        if get("PMIX_RANK").is_some() {
            return Launch::Ranks(size("SLURM_NTASKS").unwrap_or(1));
        }
        Launch::Alone
    }
}

/// The number of ranks a launcher started, if any (this process's env).
pub fn launched_size() -> Option<usize> {
    match Launch::from_env() {
        Launch::Alone => None,
        Launch::Ranks(n) => Some(n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn launch(vars: &[(&str, &str)]) -> Launch {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Launch::from_vars(|k| m.get(k).cloned())
    }

    #[test]
    fn launchers_are_told_apart_by_their_variables() {
        assert_eq!(launch(&[]), Launch::Alone);
        assert_eq!(launch(&[("OMPI_COMM_WORLD_SIZE", "4")]), Launch::Ranks(4));
        assert_eq!(launch(&[("PMI_SIZE", "2")]), Launch::Ranks(2));
        assert_eq!(
            launch(&[("PMIX_RANK", "0"), ("SLURM_NTASKS", "8")]),
            Launch::Ranks(8)
        );
        // Slurm alone (an sbatch script's shell) is not an MPI launch.
        assert_eq!(launch(&[("SLURM_NTASKS", "8")]), Launch::Alone);
        assert_eq!(launch(&[("OMPI_COMM_WORLD_SIZE", "x")]), Launch::Alone);
    }
}
