//! The archive point: every agent evaluated (its exact BDs and quality on
//! fresh episodes), the method told, then after the round's metrics line
//! the checkpoints, the archive records and the resume point; and the
//! budget the run loop counts against `total_steps`.

use super::*;

impl Population<'_> {
    /// The env steps per agent `total_steps` counts: the training play's,
    /// and with `qd.count_evaluation` each agent's share of the archive
    /// points' evaluation episodes.
    pub(super) fn budget_spent(&self) -> u64 {
        let count_evaluation = self.cfg.qd.as_ref().is_some_and(|q| q.count_evaluation);
        match count_evaluation {
            true => self.state.steps + self.state.eval_steps / self.cfg.population.0 as u64,
            false => self.state.steps,
        }
    }

    /// Evaluates every agent for the archive point at this step and hands
    /// the evaluations to the method (an archive method's archive takes
    /// them in); [`Population::record_point`] writes them.
    pub(super) fn evaluate_point(&mut self) -> Result<Vec<(f64, Vec<f64>)>, TrainError> {
        let every = self.cfg.archive.every_steps(self.cfg.total_steps);
        let s = &mut self.state;
        while s.next_archive <= s.steps {
            s.next_archive += every;
        }
        let step = s.steps;
        let local = self
            .evaluate_all(step)
            .into_iter()
            .map(|r| r.map_err(|x| self.setup.actor_error(x)))
            .collect::<Result<Vec<_>, _>>()?;
        let (evals, played) = self.ranks.all_gather_evals(&local)?;
        if crate::train::config::has_archive(self.cfg.method) {
            self.state.eval_steps += played;
        }
        self.method.archived(&evals);
        Ok(evals)
    }

    /// Checkpoints every agent, appends the archive records of `evals`
    /// ([`Population::evaluate_point`]) and writes the resume point, after
    /// the round's metrics line, so the resume point holds it. Returns the
    /// records written.
    pub(super) fn record_point(
        &mut self,
        evals: Vec<(f64, Vec<f64>)>,
    ) -> Result<usize, TrainError> {
        let step = self.state.steps;
        let Some(all) = self.ranks.gather_agents(
            &self.agents,
            self.state.iteration,
            carried::tensors(&self.envs, self.ranks.mine.start)?,
        )?
        else {
            return Ok(0);
        };
        let (Some(archive), Some(metrics)) = (self.archive.as_mut(), self.metrics.as_mut()) else {
            return Err(internal("rank 0 has no run directory writers"));
        };
        for (j, (quality, bd)) in evals.into_iter().enumerate() {
            let ck = format!("ckpt/a{j}_s{step}.safetensors");
            rundir::save_checkpoint(&self.run_dir.join(&ck), &all.parameters(j))
                .map_err(TrainError::Io)?;
            archive
                .append(&Record {
                    agent: j as u64,
                    step,
                    quality,
                    bd,
                    checkpoint: Some(ck),
                })
                .map_err(|x| TrainError::Io(x.to_string()))?;
        }
        archive.sync().map_err(|x| TrainError::Io(x.to_string()))?;
        metrics
            .sync_data()
            .map_err(|x| TrainError::Io(format!("{}: {x}", self.metrics_path.display())))?;
        self.state.agents = all
            .agents
            .into_iter()
            .zip(&self.monitor.windows)
            .map(|(a, w)| AgentState {
                window: w.clone(),
                ..a
            })
            .collect();
        let mut tensors: Vec<_> = all.tensors.into_iter().collect();
        tensors.extend(rundir::exact::tensors(&self.state.agents).map_err(TrainError::Internal)?);
        let saved = self.method.save()?;
        tensors.extend(saved.tensors);
        self.state.method = saved.scalars;
        // The experience (TD3's replay buffers): rank 0's own agents write
        // theirs; the other ranks' came in the gather. In agent order.
        let mut experience = rundir::save_experience(
            &self.run_dir,
            self.state.iteration,
            &self.agents,
            self.ranks.mine.start,
        )
        .map_err(TrainError::Io)?;
        let others = all.experience;
        rundir::experience::write_files(&self.run_dir, &others).map_err(TrainError::Io)?;
        experience.extend(others.into_iter().map(|(name, _)| name));
        rundir::save_state_tensors(&self.run_dir, tensors, self.state.clone(), experience)
            .map_err(TrainError::Io)?;
        Ok(self.ranks.n())
    }

    /// Every agent's archive evaluation at `step` (in parallel).
    fn evaluate_all(&mut self, step: u64) -> Vec<Result<Evaluation, ActorError>> {
        let cfg = self.cfg;
        let setup = self.setup;
        let actors: Vec<&dyn Actor> = self.agents.iter().map(|a| a.actor()).collect();
        let eval_envs = &mut self.eval_envs;
        let first = self.ranks.mine.start;
        self.pool.install(|| {
            actors
                .par_iter()
                .zip(eval_envs.par_iter_mut())
                .enumerate()
                .map(|(i, (actor, env))| {
                    let j = first + i;
                    let mut rng = rng_for(cfg.seed, &[stream::EVALUATION, j as u64, step]);
                    let seed = env_seed::evaluation(cfg.seed, j, step);
                    evaluate_agent(
                        *actor,
                        env.as_mut(),
                        &setup.layout,
                        &setup.evaluator,
                        &EvalPlan {
                            episodes: cfg.archive.eval_episodes.0,
                            seed,
                            greedy: cfg.archive.deterministic,
                        },
                        &mut rng,
                    )
                })
                .collect()
        })
    }
}
