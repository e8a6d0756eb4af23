//! Evaluator and encoder throughput, each reported beside its baseline from
//! the same run:
//!
//! - the exact evaluator on Atari-like data for `bd_specs/atari.bd`, against a
//!   hand-written fused Rust loop computing the same five BDs (one thread each);
//! - the encoder's `update` in ns/step for `atari.bd` and `hopper.bd`.
//!
//! `cargo bench --bench evaluator` (steps: `QSD_BENCH_STEPS`, default 10M).
//! `QSD_BENCH_NPZ=file.npz` evaluates that file instead (see scripts/bench-eval): the trusted
//! `evaluate` and the checked one `Spec.evaluate` runs, alternated `QSD_BENCH_REPS` times.

use qsd::compile::{Batch, Column, ColumnRef, Encoder, Evaluator};
use std::time::Instant;

const ALE: [&str; 18] = qsd::schema::builtins::ALE_ACTIONS;

fn program(path: &str) -> qsd::ir::Program {
    let checked = qsd::lang::check_bytes(&std::fs::read(path).expect("spec"));
    checked.program.expect("valid spec")
}

/// Sticky random ALE actions in episodes of 500..5000 steps (xorshift, fixed seed).
fn atari_like(steps: usize) -> (Vec<usize>, Vec<i64>) {
    let mut s = 0x9E3779B97F4A7C15u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut actions = Vec::with_capacity(steps);
    let mut lengths = Vec::new();
    while actions.len() < steps {
        let len = (500 + next() % 4500) as usize;
        let len = len.min(steps - actions.len());
        let mut a = (next() % 18) as i64;
        for _ in 0..len {
            if next() % 10 < 4 {
                a = (next() % 18) as i64;
            }
            actions.push(a);
        }
        lengths.push(len);
    }
    (lengths, actions)
}

/// The five Table 8 BDs by hand, one fused pass per episode.
fn hand_written(lengths: &[usize], actions: &[i64]) -> Vec<[f64; 5]> {
    let mask = |c: &str| {
        ALE.iter()
            .enumerate()
            .fold(0u32, |m, (i, n)| if n.contains(c) { m | 1 << i } else { m })
    };
    let (fire, left, right, up, down) = (
        mask("FIRE"),
        mask("LEFT"),
        mask("RIGHT"),
        mask("UP"),
        mask("DOWN"),
    );
    let mut out = Vec::with_capacity(lengths.len());
    let mut at = 0;
    for &len in lengths {
        let ep = &actions[at..at + len];
        let (mut nf, mut nl, mut nr, mut nu, mut nd, mut ch) = (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
        let mut prev = ep[0];
        for (t, &a) in ep.iter().enumerate() {
            let bit = 1u32 << a;
            nf += u64::from(bit & fire != 0);
            nl += u64::from(bit & left != 0);
            nr += u64::from(bit & right != 0);
            nu += u64::from(bit & up != 0);
            nd += u64::from(bit & down != 0);
            ch += u64::from(t > 0 && a != prev);
            prev = a;
        }
        let n = len as f64;
        out.push([
            n / 900.0 / 3.0,
            15.0 * nf as f64 / n / 3.0,
            (15.0 * ch as f64 / n).ln() / 15.0,
            (nl as f64 / (nr.max(1)) as f64).ln() / 15.0,
            (nu as f64 / (nd.max(1)) as f64).ln() / 15.0,
        ]);
        at += len;
    }
    out
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(r);
    }
    (best, last.expect("runs >= 1"))
}

fn main() {
    let steps: usize = std::env::var("QSD_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000_000);
    let atari = program("bd_specs/atari.bd");
    let evaluator = Evaluator::new(atari.clone());
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");

    if let Ok(npz) = std::env::var("QSD_BENCH_NPZ") {
        npz_bench(&npz, &evaluator, &atari.schema, &one);
        return;
    }

    let (lengths, actions) = atari_like(steps);
    // `QSD_BENCH_ONLY=encoder`: skip the evaluator (e.g. to count instructions under callgrind).
    let encoder_only = std::env::var("QSD_BENCH_ONLY").is_ok_and(|v| v == "encoder");
    if !encoder_only {
        evaluator_bench(&evaluator, &one, &lengths, &actions);
    }
    encoder_benches(&actions, steps.min(2_000_000));
}

/// Compute only, the file already loaded: the side-by-side figure for NumPy
/// and `Spec.evaluate`. The trusted and the checked evaluation (what
/// `Spec.evaluate` runs) alternate `QSD_BENCH_REPS` times (default 3).
fn npz_bench(
    npz: &str,
    evaluator: &Evaluator,
    schema: &qsd::schema::Schema,
    one: &rayon::ThreadPool,
) {
    let reps: usize = std::env::var("QSD_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let set = qsd::traj::read(npz.as_ref(), schema, &["action"]).expect("npz");
    let batch = Batch::from_traj(&set, schema);
    let (mut plain, mut checked) = (vec![], vec![]);
    for _ in 0..reps.max(1) {
        plain.push(
            best_of(1, || {
                one.install(|| evaluator.evaluate(&batch).expect("finite"))
            })
            .0,
        );
        let check = || one.install(|| evaluator.evaluate_checked(&batch).expect("valid"));
        checked.push(best_of(1, check).0);
    }
    let steps = set.total_steps() as f64;
    let (p, c) = (min_median(&mut plain), min_median(&mut checked));
    println!(
        "qsd evaluator (1 thread) on {npz}: min {:.4} s, median {:.4} s of {reps}, {:.1} Msteps/s",
        p.0,
        p.1,
        steps / p.0 / 1e6
    );
    println!(
        "qsd evaluator, checked (1 thread): min {:.4} s, median {:.4} s; {:.2}x the unchecked (medians)",
        c.0,
        c.1,
        c.1 / p.1
    );
}

fn min_median(xs: &mut [f64]) -> (f64, f64) {
    xs.sort_by(f64::total_cmp);
    (xs[0], xs[xs.len() / 2])
}

fn evaluator_bench(
    evaluator: &Evaluator,
    one: &rayon::ThreadPool,
    lengths: &[usize],
    actions: &[i64],
) {
    let steps = actions.len();
    let batch = Batch {
        episode_lengths: lengths,
        columns: vec![
            Some(Column {
                data: ColumnRef::I64(actions),
                width: 1,
            }),
            None,
            None,
            None,
        ],
    };
    let (t_hand, hand) = best_of(3, || hand_written(lengths, actions));
    let (t_eval, rows) = best_of(3, || {
        one.install(|| evaluator.evaluate(&batch).expect("finite"))
    });
    let (t_par, _) = best_of(3, || evaluator.evaluate(&batch).expect("finite"));
    for (r, h) in rows.iter().zip(&hand) {
        for (x, y) in r.iter().zip(h) {
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "evaluator {x} vs hand-written {y}"
            );
        }
    }
    let ms = |t: f64| steps as f64 / t / 1e6;
    println!(
        "evaluator, atari.bd, {steps} steps in {} episodes:",
        lengths.len()
    );
    println!(
        "  hand-written fused loop  {:8.4} s  {:7.1} Msteps/s",
        t_hand,
        ms(t_hand)
    );
    println!("  qsd evaluator, 1 thread  {:8.4} s  {:7.1} Msteps/s  ({:.2}x the hand-written loop's time)", t_eval, ms(t_eval), t_eval / t_hand);
    println!(
        "  qsd evaluator, all cores {:8.4} s  {:7.1} Msteps/s",
        t_par,
        ms(t_par)
    );
}

fn encoder_benches(actions: &[i64], steps: usize) {
    // Baselines: the paper's hand-made encoding (C.4) updated by hand, per step.
    let masks: Vec<u32> = ["FIRE", "LEFT", "RIGHT", "UP", "DOWN"]
        .iter()
        .map(|c| {
            ALE.iter()
                .enumerate()
                .fold(0u32, |m, (i, n)| if n.contains(c) { m | 1 << i } else { m })
        })
        .collect();
    let mut hand = [0.0f64; 8];
    encoder_bench(
        "bd_specs/atari.bd",
        steps,
        |i, row| row[0] = actions[i % actions.len()] as f64,
        |row| {
            let a = row[0];
            let bit = 1u32 << (a as u32);
            hand[0] += 1.0;
            for (k, m) in masks.iter().enumerate() {
                hand[1 + k] += f64::from(u8::from(bit & m != 0));
            }
            hand[6] += f64::from(u8::from(hand[0] > 1.0 && a != hand[7]));
            hand[7] = a;
            std::hint::black_box(&hand);
        },
    );
    let mut sums = [0.0f64; 5];
    encoder_bench(
        "bd_specs/hopper.bd",
        steps,
        |i, row| {
            for (k, x) in row.iter_mut().enumerate() {
                *x = ((i * 31 + k * 17) % 200) as f64 / 100.0 - 1.0;
            }
        },
        |row| {
            // Schema order: action(3), obs(11), reward, x_position, x_velocity.
            sums[0] += 1.0;
            sums[1] += row[14];
            for j in 0..3 {
                sums[2 + j] += row[j];
            }
            std::hint::black_box(&sums);
        },
    );
}

fn encoder_bench(
    spec: &str,
    steps: usize,
    fill: impl Fn(usize, &mut [f64]),
    mut baseline: impl FnMut(&[f64]),
) {
    let mut enc = Encoder::new(program(spec), 1000);
    let mut rows = vec![0.0; 4096 * enc.row_width()];
    let w = enc.row_width();
    for i in 0..4096 {
        fill(i, &mut rows[i * w..(i + 1) * w]);
    }
    let (t, _) = best_of(3, || {
        enc.reset();
        for i in 0..steps {
            enc.update(&rows[(i % 4096) * w..(i % 4096 + 1) * w]);
        }
        enc.finalize().expect("finite")
    });
    let (t0, _) = best_of(3, || {
        for i in 0..steps {
            baseline(&rows[(i % 4096) * w..(i % 4096 + 1) * w]);
        }
    });
    println!(
        "encoder update, {spec}: {:.1} ns/step; hand-written accumulator update {:.1} ns/step ({:.2}x)",
        t / steps as f64 * 1e9,
        t0 / steps as f64 * 1e9,
        t / t0
    );
}
