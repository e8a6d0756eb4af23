//! QD-PG's defining steps on small learners: the diversity reward against
//! the state descriptors (its gradient in the descriptor checked by
//! central finite differences), ONE buffer filled by every offspring and
//! the shared critics trained from it, offspring moved up the critic they
//! follow, and the MAP-Elites insertion keeping each cell's actor.

use super::descriptors::Descriptors;
use super::learner::{Along, Learner, Params};
use super::*;
use crate::env::Action;
use crate::train::backbone::td3::nets::q;
use crate::train::backbone::td3::Td3Config;
use crate::train::backbone::ActSpace;
use crate::train::experience::Step;
use crate::train::population::methods::qd_archive::Cells;
use candle_core::{DType, Device};

fn dims() -> Dims {
    Dims {
        obs: 3,
        feats: 2,
        bds: 2,
        space: ActSpace::Continuous {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        },
    }
}

fn td3() -> Td3Config {
    Td3Config {
        hidden: vec![16],
        batch_size: 32,
        ..Td3Config::default()
    }
}

fn learner() -> Learner {
    let s = QdPgConfig {
        descriptor_threshold: 0.05,
        ..QdPgConfig::default()
    };
    Learner::new(&td3(), &s, &dims(), 3).unwrap()
}

/// Agent `j`'s vector step `t` on one env: its observations carry `j` in
/// their first entry, its action is `j`'s own, the reward is higher for a
/// larger first action component.
fn step(j: usize, t: usize) -> Step {
    let obs = |t: usize| vec![j as f32, (t as f32 * 0.3).sin(), (t as f32 * 0.7).cos()];
    let a = vec![0.3 * j as f64 - 0.6 + 0.05 * (t % 3) as f64, -0.2];
    Step {
        envs: 1,
        obs: obs(t),
        feats: vec![0.1, 0.2],
        rewards: vec![a[0]],
        actions: vec![Action::Continuous(a)],
        terminated: vec![false],
        truncated: vec![t % 10 == 9],
        next_obs: obs(t + 1),
        next_feats: vec![0.1, 0.2],
        final_bd: vec![(t % 10 == 9).then(|| vec![0.0, 0.0])],
        bd_reward: vec![],
        sensitivity: vec![],
        action_effect: vec![],
    }
}

/// A learner fed 20 steps by each of 3 offspring.
fn fed() -> Learner {
    let mut l = learner();
    for j in 0..3 {
        for t in 0..20 {
            l.observe(&step(j, t)).unwrap();
        }
    }
    l
}

/// Σ |a − b| over the entries.
fn distance(a: &Tensor, b: &Tensor) -> f32 {
    let d = (a - b).and_then(|d| d.abs()).and_then(|d| d.sum_all());
    d.and_then(|d| d.to_scalar::<f32>()).unwrap()
}

fn actor(l: &Learner) -> Params {
    l.quality
        .nets
        .named_tensors()
        .into_iter()
        .filter(|(k, _)| k.starts_with("actor."))
        .collect()
}

#[test]
fn the_diversity_reward_climbs_away_from_the_nearest_descriptors() {
    let mut d = Descriptors::new(2, 100, 0.0);
    let stored = [
        [0.0f32, 0.0],
        [0.5, 0.1],
        [-0.4, 0.6],
        [0.9, 0.9],
        [-0.8, -0.7],
    ];
    for s in &stored {
        assert!(d.insert(s));
    }
    let x = [0.2f32, 0.3];
    let k = 3;
    // Central differences of the reward in the descriptor.
    let h = 1e-3f32;
    let fd: Vec<f64> = (0..2)
        .map(|i| {
            let (mut up, mut down) = (x, x);
            up[i] += h;
            down[i] -= h;
            (d.novelty(&up, k) - d.novelty(&down, k)) / (2.0 * f64::from(h))
        })
        .collect();
    // Independently: (1/k) Σ over the k nearest of the unit vector from
    // each toward x, i.e. away from the nearest descriptors.
    let mut by_distance: Vec<(f64, [f64; 2])> = stored
        .iter()
        .map(|s| {
            let v = [f64::from(x[0] - s[0]), f64::from(x[1] - s[1])];
            ((v[0] * v[0] + v[1] * v[1]).sqrt(), v)
        })
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut expected = [0.0; 2];
    for (n, v) in &by_distance[..k] {
        expected[0] += v[0] / n / k as f64;
        expected[1] += v[1] / n / k as f64;
    }
    for i in 0..2 {
        assert!((fd[i] - expected[i]).abs() < 2e-3, "{fd:?} vs {expected:?}");
    }
    let (nearest, away) = (
        by_distance[0].1,
        fd[0] * by_distance[0].1[0] + fd[1] * by_distance[0].1[1],
    );
    assert!(
        away > 0.0,
        "the gradient points away from the nearest, {nearest:?}"
    );
    // A step along it raises the reward.
    let moved = [x[0] + 0.01 * fd[0] as f32, x[1] + 0.01 * fd[1] as f32];
    assert!(d.novelty(&moved, k) > d.novelty(&x, k));
    // Mean distance to the k nearest, and to all when fewer are stored.
    assert_eq!(Descriptors::new(2, 4, 0.0).novelty(&x, k), 0.0);
    let two = [by_distance[0].0, by_distance[1].0];
    assert!((d.novelty(&x, 2) - (two[0] + two[1]) / 2.0).abs() < 1e-6);
}

#[test]
fn descriptors_enter_beyond_the_threshold_and_replace_the_oldest_when_full() {
    let mut d = Descriptors::new(1, 3, 0.5);
    assert!(d.insert(&[0.0]));
    assert!(!d.insert(&[0.4]), "within the threshold of 0");
    assert!(!d.insert(&[f32::NAN]));
    assert!(d.insert(&[1.0]) && d.insert(&[2.0]));
    assert_eq!(d.len(), 3);
    assert!(d.insert(&[3.0]), "full: replaces the oldest (0)");
    assert_eq!(d.len(), 3);
    assert!(d.insert(&[0.0]), "0 was replaced, so it enters again");
    let (rows, next) = d.save().unwrap();
    let mut back = Descriptors::new(1, 3, 0.5);
    back.restore(&rows, next).unwrap();
    assert_eq!(back.novelty(&[0.7], 2), d.novelty(&[0.7], 2));
}

#[test]
fn one_buffer_holds_every_offspring_and_both_shared_critics_train_on_it() {
    let mut l = fed();
    assert_eq!(l.buffer.len(), 60);
    // Each offspring's transitions are in the one buffer.
    let obs = l.buffer.columns()[0].2.to_vec();
    for j in 0..3 {
        let rows = obs.chunks(3).filter(|o| o[0] == j as f32).count();
        assert_eq!(rows, 20, "offspring {j}");
    }
    // The diversity reward of a batch is each action's novelty.
    let b = l.buffer.gather(&[0, 25, 59]).unwrap();
    let db = l.diversity_batch(&b).unwrap();
    let actions: Vec<Vec<f32>> = b.action.to_vec2().unwrap();
    let rewards: Vec<Vec<f32>> = db.reward.to_vec2().unwrap();
    for (a, r) in actions.iter().zip(&rewards) {
        assert_eq!(r[0], l.descriptors.novelty(a, 5) as f32);
    }
    assert!(rewards.iter().any(|r| r[0] > 0.0));
    let before = |c: &learner::Critic| c.nets.named_tensors();
    let (q0, d0) = (before(&l.quality), before(&l.diversity));
    let losses = l.train(4).unwrap();
    assert_eq!(l.steps, 4);
    for name in ["quality_critic", "diversity_critic"] {
        assert!(losses.get(name).is_some_and(f64::is_finite), "{losses:?}");
    }
    let changed = |c: &learner::Critic, old: &[(String, Tensor)]| {
        let now: HashMap<_, _> = c.nets.named_tensors().into_iter().collect();
        old.iter()
            .filter(|(k, _)| k.starts_with("critic1."))
            .any(|(k, t)| distance(t, &now[k]) > 0.0)
    };
    assert!(changed(&l.quality, &q0) && changed(&l.diversity, &d0));
}

/// The mean of `critic`'s Q1 at the buffer's states and `actor`'s actions.
fn mean_q(l: &Learner, along: Along, actor: &Params) -> f64 {
    let c = match along {
        Along::Quality => &l.quality,
        Along::Diversity => &l.diversity,
    };
    let view = c.nets.with_actor(actor).unwrap();
    let idx: Vec<usize> = (0..l.buffer.len()).collect();
    let b = l.buffer.gather(&idx).unwrap();
    let a = view.act(&b.obs).unwrap();
    let v = q(&c.nets.critic1, &b.obs, &a).unwrap().mean_all().unwrap();
    v.to_dtype(DType::F64).unwrap().to_scalar().unwrap()
}

#[test]
fn an_offspring_climbs_the_critic_it_follows_and_its_parent_stays() {
    let mut l = fed();
    l.train(20).unwrap();
    let parent = actor(&l);
    let copy: Params = parent
        .iter()
        .map(|(k, t)| (k.clone(), t.copy().unwrap()))
        .collect();
    for along in [Along::Quality, Along::Diversity] {
        let mut rng = rng_for(9, &[]);
        let child = l.vary(&parent, along, 10, 1e-2, &mut rng).unwrap();
        assert!(
            mean_q(&l, along, &child) > mean_q(&l, along, &parent),
            "{along:?}"
        );
        // The parent (and so the archive's elite) is not moved.
        for (k, t) in &parent {
            assert_eq!(distance(t, &copy[k]), 0.0, "{k}");
        }
    }
    assert_eq!(along(0, 5), Along::Quality);
    assert_eq!(along(2, 5), Along::Quality);
    assert_eq!(along(3, 5), Along::Diversity);
    assert_eq!(
        (0..4).filter(|&j| along(j, 4) == Along::Diversity).count(),
        2
    );
}

#[test]
fn an_offspring_enters_a_cell_only_when_it_beats_the_incumbent_and_the_cell_keeps_its_actor() {
    let cells = Cells::Grid {
        dims: vec![2, 2],
        bounds: vec![(-1.0, 1.0); 2],
    };
    let mut m = QdPg::new(
        QdPgConfig::default(),
        &td3(),
        &dims(),
        1,
        Archive::new(cells, 0.0),
    )
    .unwrap();
    let base = actor(&m.learner);
    let marked = |v: f32| -> Params {
        let mut p = base.clone();
        p.insert(
            "actor.mark".into(),
            Tensor::new(&[v], &Device::Cpu).unwrap(),
        );
        p
    };
    let mark = |p: &Option<Params>| -> f32 {
        p.as_ref().unwrap()["actor.mark"].to_vec1::<f32>().unwrap()[0]
    };
    m.offspring = vec![marked(1.0), marked(2.0)];
    m.archived(&[(1.0, vec![0.5, 0.5]), (5.0, vec![-0.5, -0.5])]);
    let (a, b) = (
        m.qd.cells.index(&[0.5, 0.5]),
        m.qd.cells.index(&[-0.5, -0.5]),
    );
    assert_eq!((mark(&m.policies[a]), mark(&m.policies[b])), (1.0, 2.0));
    // Worse than, or as good as, the incumbent: nothing changes.
    m.offspring = vec![marked(3.0), marked(4.0)];
    m.archived(&[(0.5, vec![0.6, 0.6]), (5.0, vec![-0.6, -0.6])]);
    assert_eq!((mark(&m.policies[a]), mark(&m.policies[b])), (1.0, 2.0));
    // Better: the offspring and its actor replace the incumbent.
    m.archived(&[(1.5, vec![0.7, 0.7]), (f64::NAN, vec![-0.5, -0.5])]);
    assert_eq!((mark(&m.policies[a]), mark(&m.policies[b])), (3.0, 2.0));
    assert_eq!(m.filled(), {
        let mut c = vec![a, b];
        c.sort();
        c
    });
}
