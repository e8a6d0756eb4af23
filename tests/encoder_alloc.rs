//! The encoder allocates nothing per step (issue 3): a counting global
//! allocator watches `update`, `features` and `bd_so_far` over whole
//! episodes of real specs.

use qsd::compile::Encoder;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn encoder(spec: &str) -> Encoder {
    let src = std::fs::read_to_string(format!("{}/{spec}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    Encoder::new(qsd::lang::check_source(&src).program.unwrap(), 1000)
}

#[test]
fn update_features_and_bd_so_far_allocate_nothing() {
    // atari: fused counts; hopper: vector indexes; humanoid: the vector form;
    // hopper_gait: prev, if, var and friends.
    for spec in [
        "bd_specs/atari.bd",
        "bd_specs/hopper.bd",
        "bd_specs/humanoid.bd",
        "bd_specs/hopper_gait.bd",
    ] {
        let mut enc = encoder(spec);
        let w = enc.row_width();
        let mut row = vec![0.0; w];
        let mut feats = vec![0.0f32; enc.num_features()];
        for episode in 0..2 {
            enc.reset();
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            for t in 0..500 {
                for (k, x) in row.iter_mut().enumerate() {
                    // Ids 0..17 for discrete streams, values in [-1, 1] otherwise.
                    *x = ((t * 7 + k * 3 + episode) % 18) as f64 / 17.0;
                }
                row[0] = ((t * 5) % 18) as f64;
                enc.update(&row);
                enc.features(&mut feats);
                if t % 50 == 49 {
                    enc.bd_so_far().map(|b| b.len()).unwrap_or(0);
                }
            }
            let after = ALLOCATIONS.load(Ordering::Relaxed);
            assert_eq!(
                after - before,
                0,
                "{spec}: allocations in episode {episode}"
            );
        }
    }
}
