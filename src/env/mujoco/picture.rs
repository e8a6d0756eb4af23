//! A MuJoCo env's picture for `qsd render`: mujoco-rs' offscreen renderer
//! (its `renderer` feature: an EGL pbuffer context, Mesa's software
//! rasterizer on a machine without a GPU), 320×240, a camera tracking the
//! torso from the side as Gymnasium's default camera does (distance 3,
//! elevation −20°).
//!
//! A GL context belongs to one thread and is not `Send`, while an `Env` is:
//! so the renderer lives in a thread-local, made on the first frame of a
//! model on that thread.

use super::super::EnvError;
use crate::render::Frame;
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase, MjvCamera};
use mujoco_rs::renderer::MjRenderer;
use std::cell::RefCell;
use std::sync::Arc;

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

thread_local! {
    /// The renderer of the model it was made for (by address).
    static RENDERER: RefCell<Option<(usize, MjRenderer)>> = const { RefCell::new(None) };
}

/// The picture of `data`'s current state.
pub(super) fn frame(id: &str, data: &mut MjData<Arc<MjModel>>) -> Result<Frame, EnvError> {
    let fail = |message: String| EnvError::Backend {
        id: id.into(),
        message,
    };
    let key = std::ptr::from_ref::<MjModel>(data.model()) as usize;
    RENDERER.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().is_none_or(|(k, _)| *k != key) {
            *slot = Some((key, make(data.model()).map_err(fail)?));
        }
        let Some((_, r)) = slot.as_mut() else {
            return Err(fail("no renderer".into()));
        };
        r.sync_data(data)
            .map_err(|e| fail(format!("rendering: {e}")))?;
        r.render().map_err(|e| fail(format!("rendering: {e}")))?;
        let rgb = r
            .rgb_flat()
            .ok_or_else(|| fail("the renderer gave no RGB image".into()))?;
        Ok(Frame {
            width: WIDTH as usize,
            height: HEIGHT as usize,
            rgb: rgb.to_vec(),
        })
    })
}

fn make(model: &MjModel) -> Result<MjRenderer, String> {
    let torso = model
        .name_to_id(MjtObjBase::mjOBJ_BODY, "torso")
        .unwrap_or(1);
    let mut camera = MjvCamera::new_tracking(torso);
    camera.distance = 3.0;
    camera.elevation = -20.0;
    camera.azimuth = 90.0;
    MjRenderer::builder()
        .width(WIDTH)
        .height(HEIGHT)
        .camera(camera)
        .build(model)
        .map_err(|e| {
            format!(
                "no offscreen OpenGL context ({e}); install EGL and Mesa (Debian: apt-get install \
                 libegl1 libegl-mesa0 libgl1-mesa-dri)"
            )
        })
}

#[cfg(test)]
mod tests {
    use crate::env::{self, Action, EnvOptions};

    /// A real hopper episode rendered offscreen: size, motion, two action
    /// sequences, determinism.
    #[test]
    fn a_hopper_episode_renders_from_a_tracking_camera() {
        let play = |push: f64| {
            let mut e = env::make("mujoco/hopper", &EnvOptions::default()).expect("hopper");
            e.reset(Some(0)).unwrap();
            let mut frames = vec![e.frame().expect("a picture").expect("rendered")];
            let started = std::time::Instant::now();
            for _ in 0..20 {
                let step = e
                    .step(&Action::Continuous(vec![push, -push, push]))
                    .unwrap();
                frames.push(e.frame().expect("a picture").expect("rendered"));
                if step.done() {
                    break;
                }
            }
            let ms = started.elapsed().as_secs_f64() * 1e3 / (frames.len() - 1) as f64;
            eprintln!(
                "hopper: {} frames, {ms:.2} ms per step + frame",
                frames.len()
            );
            frames
        };
        let a = play(1.0);
        assert_eq!((a[0].width, a[0].height), (320, 240));
        assert!(a.len() > 5);
        assert_ne!(a[0], a[a.len() - 1], "the hopper moves");
        let b = play(-1.0);
        assert_ne!(a[5], b[5], "other torques, another picture");
        assert_eq!(a, play(1.0), "same actions, same frames");
    }
}
