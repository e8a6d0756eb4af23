//! EDO-CS's defining steps, on small TD3 agents.

mod steps {
    use super::super::*;
    use crate::train::backbone::{self, ActSpace, Dims, Needs};
    use crate::train::population::methods::qd_archive::Cells;

    const SIGMA: f64 = 0.1;
    const ALPHA: f64 = 0.05;

    /// `k` groups of 3 small TD3 agents, and EDO-CS over them with w = 1
    /// fixed (quality only) unless `weight` says otherwise.
    fn setup(k: usize, weight: f64) -> (Vec<Box<dyn Backbone>>, EdoCs) {
        let yaml = "env: { id: testbed/torque }\nbd: x.bd\ndiversity: { measure: mean_pairwise }\n\
                    total_steps: 1000\nbackbone: td3\ntd3: { hidden: [4], round_steps: 10, learning_starts: 100 }\n";
        let cfg = crate::train::config::parse(yaml, "c.yaml", ".".into())
            .unwrap()
            .config;
        let dims = Dims {
            obs: 3,
            feats: 1,
            bds: 1,
            space: ActSpace::Continuous {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            },
        };
        let agents = (0..3 * k)
            .map(|j| {
                backbone::build(
                    &cfg,
                    dims.clone(),
                    1,
                    Needs::default(),
                    &mut rng_for(9, &[j as u64]),
                )
                .unwrap()
            })
            .collect();
        let s = EdoCsConfig {
            clusters: k,
            sigma: SIGMA,
            step_size: ALPHA,
            initial_weight: weight,
            weight_delta: 0.0,
            ..EdoCsConfig::default()
        };
        let qd = Archive::new(
            Cells::Grid {
                dims: vec![4],
                bounds: vec![(0.0, 1.0)],
            },
            0.0,
        );
        (agents, EdoCs::new(s, 11, 3 * k, qd))
    }

    /// Generation 0 as the loop runs it on one process: each group's
    /// parent read from its slot-0 agent, the workers loaded.
    fn start(es: &mut EdoCs, agents: &mut [Box<dyn Backbone>]) {
        let comm = crate::comm::Comm::single();
        let ranks = Ranks::new(&comm, agents.len()).unwrap();
        es.read_parents(agents, &ranks).unwrap();
        es.load_workers(agents, 0).unwrap();
    }

    fn flat(p: &Params) -> Vec<f32> {
        p.iter()
            .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect()
    }

    /// ε of agent `j` in generation `g`, drawn here entry by entry.
    fn eps(len: usize, g: u64, j: usize) -> Vec<f32> {
        let mut rng = rng_for(11, &[stream::EDO_CS_NOISE, g, j as u64]);
        (0..len).map(|_| normal(&mut rng) as f32).collect()
    }

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn workers_are_the_parent_and_its_gaussian_perturbations() {
        let (mut agents, mut es) = setup(1, 1.0);
        let parent = parameters_copy(agents[0].as_ref()).unwrap();
        start(&mut es, &mut agents);
        let c = flat(&parent);
        close(&flat(&parameters_copy(agents[0].as_ref()).unwrap()), &c);
        for (j, agent) in agents.iter().enumerate().skip(1) {
            let e = eps(c.len(), 0, j);
            let want: Vec<f32> = c
                .iter()
                .zip(&e)
                .map(|(x, n)| x + SIGMA as f32 * n)
                .collect();
            close(&flat(&parameters_copy(agent.as_ref()).unwrap()), &want);
        }
    }

    #[test]
    fn the_es_step_follows_the_better_perturbation_and_each_cluster_keeps_one() {
        let (mut agents, mut es) = setup(2, 1.0);
        start(&mut es, &mut agents);
        let c0 = flat(&parameters_copy(agents[0].as_ref()).unwrap());
        // Group 0 (BDs near 0): its parent is the best of its cluster, and
        // perturbation 1 beats perturbation 2; group 1 (BDs near 1) likewise.
        let evals: Vec<(f64, Vec<f64>)> = [
            (3.0, 0.0),
            (2.0, 0.05),
            (1.0, 0.1),
            (6.0, 1.0),
            (5.0, 0.95),
            (4.0, 0.9),
        ]
        .iter()
        .map(|&(q, b)| (q, vec![b]))
        .collect();
        es.generation_step(&mut agents, 0, &evals).unwrap();
        // Centred ranks over two: +0.5 for the better, −0.5 for the worse.
        let scale = (ALPHA / (2.0 * SIGMA)) as f32;
        let (e1, e2) = (eps(c0.len(), 0, 1), eps(c0.len(), 0, 2));
        let want: Vec<f32> = (0..c0.len())
            .map(|i| c0[i] + scale * 0.5 * e1[i] + scale * -0.5 * e2[i])
            .collect();
        let survivors: Vec<(f64, Vec<f64>)> = es
            .survivors
            .iter()
            .map(|s| (s.quality, s.bd.clone()))
            .collect();
        assert_eq!(survivors.len(), 2, "one per cluster");
        assert!(survivors.contains(&(3.0, vec![0.0])) && survivors.contains(&(6.0, vec![1.0])));
        // The group whose parent is survivor 0 starts from its ES step.
        let g = (0..2).find(|&g| es.survivors[g].bd == vec![0.0]).unwrap();
        close(
            &flat(&parameters_copy(agents[3 * g].as_ref()).unwrap()),
            &want,
        );
        assert_eq!(es.generation, 1);
    }

    #[test]
    fn an_older_survivor_that_beats_the_new_parent_in_its_cluster_is_kept_unmoved() {
        let (mut agents, mut es) = setup(1, 1.0);
        let old = parameters_copy(agents[1].as_ref()).unwrap();
        es.survivors = vec![Survivor {
            quality: 10.0,
            bd: vec![0.5],
            params: old.clone(),
        }];
        start(&mut es, &mut agents);
        let evals: Vec<(f64, Vec<f64>)> = (0..3).map(|j| (j as f64, vec![0.5])).collect();
        es.generation_step(&mut agents, 0, &evals).unwrap();
        assert_eq!(es.survivors.len(), 1);
        assert_eq!(es.survivors[0].quality, 10.0);
        close(
            &flat(&parameters_copy(agents[0].as_ref()).unwrap()),
            &flat(&old),
        );
    }

    #[test]
    fn a_perturbation_that_wins_its_cluster_becomes_the_next_parent_unmoved() {
        let (mut agents, mut es) = setup(1, 1.0);
        start(&mut es, &mut agents);
        let winner = flat(&parameters_copy(agents[2].as_ref()).unwrap());
        let evals: Vec<(f64, Vec<f64>)> =
            vec![(1.0, vec![0.5]), (2.0, vec![0.4]), (3.0, vec![0.6])];
        es.generation_step(&mut agents, 0, &evals).unwrap();
        assert_eq!(es.survivors.len(), 1);
        assert_eq!(
            (es.survivors[0].quality, es.survivors[0].bd.clone()),
            (3.0, vec![0.6])
        );
        close(
            &flat(&parameters_copy(agents[0].as_ref()).unwrap()),
            &winner,
        );
    }

    fn bits(agent: &dyn Backbone) -> Vec<u32> {
        let p = parameters_copy(agent).unwrap();
        flat(&p).iter().map(|x| x.to_bits()).collect()
    }

    /// What an MPI rank does: the whole generation step from every
    /// worker's evaluation, loading only its block of workers. Two blocks
    /// (workers 0–1 and 2–5, splitting group 0) end two generations as the
    /// whole population does in one process, bit for bit.
    #[test]
    fn each_rank_loads_its_own_workers_as_one_process_does() {
        let (mut whole, mut es) = setup(2, 0.5);
        start(&mut es, &mut whole);
        let (mut a, mut ea) = setup(2, 0.5);
        start(&mut ea, &mut a);
        let (mut b, mut eb) = setup(2, 0.5);
        start(&mut eb, &mut b);
        for gen in 0..2 {
            let evals: Vec<(f64, Vec<f64>)> = (0..6)
                .map(|j| {
                    (
                        (j * 7 % 5 + gen) as f64,
                        vec![(j as f64 * 0.17 + 0.1 * gen as f64) % 1.0],
                    )
                })
                .collect();
            es.generation_step(&mut whole, 0, &evals).unwrap();
            ea.generation_step(&mut a[..2], 0, &evals).unwrap();
            eb.generation_step(&mut b[2..], 2, &evals).unwrap();
            for j in 0..6 {
                let block = if j < 2 { &a[j] } else { &b[j] };
                assert_eq!(
                    bits(block.as_ref()),
                    bits(whole[j].as_ref()),
                    "generation {gen}, worker {j}"
                );
            }
            for other in [&ea, &eb] {
                let scored = |e: &EdoCs| -> Vec<(f64, Vec<f64>)> {
                    e.survivors
                        .iter()
                        .map(|s| (s.quality, s.bd.clone()))
                        .collect()
                };
                assert_eq!(scored(other), scored(&es));
                assert_eq!(other.weight.to_bits(), es.weight.to_bits());
            }
        }
    }

    #[test]
    fn selection_keeps_the_best_of_each_cluster() {
        let bds: Vec<Vec<f64>> = [0.0, 0.1, 0.2, 5.0, 5.1, 9.0, 9.2]
            .iter()
            .map(|&x| vec![x])
            .collect();
        let q = [1.0, 4.0, 2.0, 0.0, -1.0, 3.0, 7.0];
        let mut kept = select(&q, &bds, 3, &mut rng_for(1, &[]));
        kept.sort();
        assert_eq!(kept, vec![1, 3, 6]);
    }

    #[test]
    fn fitness_shaping_and_novelty() {
        assert_eq!(centred_ranks(&[3.0, -1.0, 2.0]), vec![0.5, -0.5, 0.0]);
        assert_eq!(centred_ranks(&[7.0]), vec![0.0]);
        let others: Vec<&[f64]> = vec![&[0.0, 0.0], &[3.0, 4.0], &[6.0, 8.0]];
        assert_eq!(novelty(&[0.0, 0.0], &others, 2), 2.5);
        assert_eq!(novelty(&[0.0, 0.0], &[], 2), 0.0);
    }

    #[test]
    fn the_quality_weight_rises_on_improvement_and_falls_after_patience() {
        let (_, mut es) = setup(1, 0.5);
        es.s.weight_delta = 0.1;
        es.s.patience = 2;
        es.adapt_weight(1.0);
        assert!((es.weight - 0.6).abs() < 1e-12);
        es.adapt_weight(0.5);
        assert!((es.weight - 0.6).abs() < 1e-12);
        es.adapt_weight(1.0);
        assert!((es.weight - 0.5).abs() < 1e-12, "two stalled generations");
    }

    #[test]
    fn novelty_ranks_drive_the_step_when_the_weight_is_zero() {
        let (mut agents, mut es) = setup(1, 0.0);
        let p = parameters_copy(agents[0].as_ref()).unwrap();
        start(&mut es, &mut agents);
        let c = flat(&p);
        // Perturbation 2 is far from everything (novel) but worse.
        let evals = vec![(9.0, vec![0.0]), (5.0, vec![0.1]), (1.0, vec![0.9])];
        es.generation_step(&mut agents, 0, &evals).unwrap();
        let scale = (ALPHA / (2.0 * SIGMA)) as f32;
        let (e1, e2) = (eps(c.len(), 0, 1), eps(c.len(), 0, 2));
        let want: Vec<f32> = (0..c.len())
            .map(|i| c[i] + scale * -0.5 * e1[i] + scale * 0.5 * e2[i])
            .collect();
        close(&flat(&parameters_copy(agents[0].as_ref()).unwrap()), &want);
    }
}

mod resume {
    use super::super::*;
    use super::tests_support::*;

    /// What `save` writes goes through `state.json`'s text and comes back
    /// bit for bit (a decimal JSON number may read back one ULP off).
    #[test]
    fn the_resume_scalars_read_back_bit_for_bit() {
        let mut es = small();
        let mut rng = rng_for(5, &[]);
        let mut draw = || normal(&mut rng) * 1e3 / 7.0;
        es.pending = Some((0..40).map(|_| (draw(), vec![draw(), draw()])).collect());
        es.weight = draw();
        es.best = Some(draw());
        for j in 0..40 {
            let bd = vec![draw().abs() % 1.0];
            es.qd.insert(Elite {
                quality: draw(),
                bd,
                agent: j,
                step: 3,
            });
        }
        let saved = es.save().unwrap();
        let text = serde_json::to_string(&saved.scalars).unwrap();
        let back: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
        let mut other = small();
        other.restore(&back, &HashMap::new()).unwrap();
        assert_eq!(other.pending, es.pending);
        assert_eq!(other.weight.to_bits(), es.weight.to_bits());
        assert_eq!(other.best, es.best);
        assert_eq!(other.qd.elites, es.qd.elites);
    }
}

mod tests_support {
    use super::super::*;
    use crate::train::population::methods::qd_archive::Cells;

    pub fn small() -> EdoCs {
        let qd = Archive::new(
            Cells::Grid {
                dims: vec![8],
                bounds: vec![(0.0, 1.0)],
            },
            0.0,
        );
        EdoCs::new(EdoCsConfig::default(), 1, 6, qd)
    }
}
