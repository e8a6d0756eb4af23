//! Atari 2600 games on the Arcade Learning Environment 0.12.1 (feature
//! `atari`; ALE is GPL-2.0-only). build.rs compiles ALE from the ale-py
//! 0.12.1 sdist's C++ sources with our C shim `csrc/ale_shim.cpp`, bound
//! here by hand-written `extern "C"` declarations; the ROMs are the ale-py
//! wheel's `ale_py/roms/*.bin`, which scripts/setup.sh copies into
//! `.deps/atari/roms/` (or set `QSD_ATARI_ROMS`).
//!
//! One agent step, as Gymnasium's `ALE/<Game>-v5` (`frameskip=4`) followed
//! by the standard DQN preprocessing:
//!
//! * the action is an index into the game's **minimal action set**, or into
//!   all 18 ALE actions with [`EnvOptions::full_action_space`] (the discrete
//!   action space, named by ALE action names); the `action` stream
//!   reports the **ALE id** (0–17) it maps to, so `action has LEFT` means the
//!   same on every game;
//! * ALE `act` is called 4 times with that id (ALE's own `frame_skip` is 1)
//!   and the rewards are summed; sticky actions are ALE's
//!   `repeat_action_probability`, applied per emulator frame inside ALE
//!   ([`EnvOptions::sticky`], default 0.25 as Gymnasium v5);
//! * the grayscale screens after the 3rd and 4th frames are max-pooled,
//!   area-resized from 210×160 to 84×84 (weighted source-area average, as
//!   OpenCV's `INTER_AREA`, rounded half to even to 0–255) and pushed onto a
//!   stack of the last 4; the observation is that stack as 4·84·84 = 28 224
//!   values in `[0, 255]`, laid out `[frame][row][column]`, oldest frame
//!   first (index `f * 7056 + r * 84 + c`). A reset fills the stack with 4
//!   copies of the reset screen;
//! * `terminated` is ALE's game over; `truncated` is ALE's
//!   `max_num_frames_per_episode` = 108 000 frames (27 000 agent steps), or
//!   [`EnvOptions::max_episode_steps`] agent steps when given;
//! * the `lives` and `ram` (128 bytes) streams are read after the step.
//!
//! Seeding: `reset(Some(seed))` sets ALE's `random_seed` to `seed mod 2^31`
//! and reloads the ROM (as ale-py's `reset(seed=…)` reloads it after
//! seeding; ale-py derives its ALE seed from the seed with NumPy's
//! `SeedSequence`, we use the seed itself, so the same seed is not the same
//! sticky-action stream as Gymnasium's). Before the first seeded reset the
//! env is seeded with 0. No no-op starts are applied.
//!
//! Bad input: an action id outside the action set or a continuous action
//! is an [`EnvError::InvalidAction`]; every shim call is checked, and the
//! shim catches C++ exceptions and refuses ROMs ALE would `exit()` on.

use super::{
    discrete_action, Action, Env, EnvError, EnvOptions, Space, StateReader, StateWriter, Step,
    StreamValue,
};
use crate::schema::{self, builtins::ALE_ACTIONS, Schema};
use std::ffi::{c_char, c_int, c_void, CString};
use std::path::PathBuf;
use std::ptr::NonNull;

// Links zlib (ALE's only library dependency) into the final binary.
use libz_sys as _;

extern "C" {
    fn qsd_ale_set_logger(mode: c_int);
    fn qsd_ale_new() -> *mut c_void;
    fn qsd_ale_free(h: *mut c_void);
    fn qsd_ale_set_int(h: *mut c_void, key: *const c_char, value: c_int) -> c_int;
    fn qsd_ale_set_float(h: *mut c_void, key: *const c_char, value: f32) -> c_int;
    fn qsd_ale_load_rom(
        h: *mut c_void,
        path: *const c_char,
        err: *mut c_char,
        err_cap: usize,
    ) -> c_int;
    fn qsd_ale_reset(h: *mut c_void) -> c_int;
    fn qsd_ale_act(h: *mut c_void, action: c_int, reward: *mut c_int) -> c_int;
    fn qsd_ale_game_over(h: *mut c_void) -> c_int;
    fn qsd_ale_truncated(h: *mut c_void) -> c_int;
    fn qsd_ale_lives(h: *mut c_void) -> c_int;
    fn qsd_ale_episode_frame(h: *mut c_void) -> c_int;
    fn qsd_ale_minimal_actions(h: *mut c_void, out: *mut c_int, cap: c_int) -> c_int;
    fn qsd_ale_ram(h: *mut c_void, out: *mut u8, cap: c_int) -> c_int;
    fn qsd_ale_screen_dims(h: *mut c_void, width: *mut c_int, height: *mut c_int) -> c_int;
    fn qsd_ale_screen_gray(h: *mut c_void, out: *mut u8, cap: usize) -> c_int;
    fn qsd_ale_screen_rgb(h: *mut c_void, out: *mut u8, cap: usize) -> c_int;
    fn qsd_ale_clone_state(
        h: *mut c_void,
        data: *mut *const u8,
        len: *mut usize,
        last_action: *mut c_int,
    ) -> c_int;
    fn qsd_ale_restore_state(
        h: *mut c_void,
        data: *const u8,
        len: usize,
        last_action: c_int,
    ) -> c_int;
}

/// The layout of [`Env::save_state`]'s fields.
const STATE_VERSION: u32 = 1;

/// Agent steps repeat the action this many emulator frames.
pub const FRAME_SKIP: usize = 4;
/// Gymnasium v5's episode cap, in emulator frames.
pub const MAX_FRAMES: i32 = 108_000;
/// The observation: a stack of this many frames …
pub const STACK: usize = 4;
/// … of this many rows and columns each.
pub const SIZE: usize = 84;
/// Console RAM bytes.
pub const RAM_SIZE: usize = 128;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Game {
    MsPacman,
    Boxing,
    FishingDerby,
    IceHockey,
    Riverraid,
}

impl Game {
    fn from_id(id: &str) -> Option<Game> {
        Some(match id {
            "atari/ms_pacman" => Game::MsPacman,
            "atari/boxing" => Game::Boxing,
            "atari/fishing_derby" => Game::FishingDerby,
            "atari/ice_hockey" => Game::IceHockey,
            "atari/riverraid" => Game::Riverraid,
            _ => return None,
        })
    }
    fn id(self) -> &'static str {
        match self {
            Game::MsPacman => "atari/ms_pacman",
            Game::Boxing => "atari/boxing",
            Game::FishingDerby => "atari/fishing_derby",
            Game::IceHockey => "atari/ice_hockey",
            Game::Riverraid => "atari/riverraid",
        }
    }
    /// The ROM file name in ale-py's `roms/` folder.
    fn rom(self) -> String {
        format!("{}.bin", &self.id()["atari/".len()..])
    }
}

/// Where the ROMs are: `$QSD_ATARI_ROMS`, else the folder scripts/setup.sh fills.
pub fn roms_dir() -> PathBuf {
    match std::env::var_os("QSD_ATARI_ROMS") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.deps/atari/roms")),
    }
}

/// An owned, non-null `ALEInterface` from the shim. Only `Ale`'s methods
/// touch the pointer, each through a checked shim call.
struct Ale(NonNull<c_void>);

// SAFETY: each `ALEInterface` is used by one thread at a time (`&mut self`
// for every call that changes it); ALE keeps no thread-affine state, and
// its only global (the logger mode) is set once, before any instance.
unsafe impl Send for Ale {}

impl Drop for Ale {
    fn drop(&mut self) {
        // SAFETY: the pointer came from `qsd_ale_new` and is freed once.
        unsafe { qsd_ale_free(self.0.as_ptr()) }
    }
}

impl Ale {
    fn new() -> Option<Ale> {
        static QUIET: std::sync::Once = std::sync::Once::new();
        // SAFETY: sets a C++ static once, before any interface exists.
        QUIET.call_once(|| unsafe { qsd_ale_set_logger(2) });
        // SAFETY: no arguments; null (failure) is checked.
        NonNull::new(unsafe { qsd_ale_new() }).map(Ale)
    }
    fn ptr(&self) -> *mut c_void {
        self.0.as_ptr()
    }
    fn set_int(&mut self, key: &str, value: i32) -> bool {
        let Ok(k) = CString::new(key) else {
            return false;
        };
        // SAFETY: valid handle and NUL-terminated key.
        unsafe { qsd_ale_set_int(self.ptr(), k.as_ptr(), value) == 0 }
    }
    fn set_float(&mut self, key: &str, value: f32) -> bool {
        let Ok(k) = CString::new(key) else {
            return false;
        };
        // SAFETY: valid handle and NUL-terminated key.
        unsafe { qsd_ale_set_float(self.ptr(), k.as_ptr(), value) == 0 }
    }
    fn load_rom(&mut self, path: &CString) -> Result<(), String> {
        let mut err = vec![0u8; 512];
        // SAFETY: valid handle, NUL-terminated path, `err` holds `err.len()` bytes.
        let rc = unsafe {
            qsd_ale_load_rom(
                self.ptr(),
                path.as_ptr(),
                err.as_mut_ptr().cast(),
                err.len(),
            )
        };
        if rc == 0 {
            return Ok(());
        }
        let end = err.iter().position(|&b| b == 0).unwrap_or(err.len());
        Err(String::from_utf8_lossy(&err[..end]).into_owned())
    }
    fn reset(&mut self) -> bool {
        // SAFETY: valid handle; the shim checks that a ROM is loaded.
        unsafe { qsd_ale_reset(self.ptr()) == 0 }
    }
    fn act(&mut self, ale_id: usize) -> Option<i32> {
        let mut reward: c_int = 0;
        let a = c_int::try_from(ale_id).ok()?;
        // SAFETY: valid handle and out-pointer; the shim range-checks the id.
        let rc = unsafe { qsd_ale_act(self.ptr(), a, &mut reward) };
        (rc == 0).then_some(reward)
    }
    fn flag(&self, f: unsafe extern "C" fn(*mut c_void) -> c_int) -> Option<bool> {
        // SAFETY: valid handle; `f` is one of the shim's 0/1/-1 queries.
        match unsafe { f(self.ptr()) } {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    }
    fn lives(&self) -> Option<i32> {
        // SAFETY: valid handle.
        let n = unsafe { qsd_ale_lives(self.ptr()) };
        (n >= 0).then_some(n)
    }
    fn episode_frame(&self) -> Option<i32> {
        // SAFETY: valid handle.
        let n = unsafe { qsd_ale_episode_frame(self.ptr()) };
        (n >= 0).then_some(n)
    }
    fn minimal_actions(&self) -> Option<Vec<usize>> {
        let mut out = [0 as c_int; 18];
        // SAFETY: valid handle; `out` holds 18 ints and the shim writes at most `cap`.
        let n = unsafe { qsd_ale_minimal_actions(self.ptr(), out.as_mut_ptr(), 18) };
        let n = usize::try_from(n).ok().filter(|&n| (1..=18).contains(&n))?;
        out[..n]
            .iter()
            .map(|&a| usize::try_from(a).ok().filter(|&a| a < ALE_ACTIONS.len()))
            .collect()
    }
    fn ram(&self, out: &mut [u8; RAM_SIZE]) -> bool {
        // SAFETY: valid handle; `out` holds RAM_SIZE bytes and the shim checks the size.
        let n = unsafe { qsd_ale_ram(self.ptr(), out.as_mut_ptr(), RAM_SIZE as c_int) };
        n == RAM_SIZE as c_int
    }
    fn screen_dims(&self) -> Option<(usize, usize)> {
        let (mut w, mut h) = (0, 0);
        // SAFETY: valid handle and out-pointers.
        let rc = unsafe { qsd_ale_screen_dims(self.ptr(), &mut w, &mut h) };
        let w = usize::try_from(w).ok()?;
        let h = usize::try_from(h).ok()?;
        (rc == 0 && w > 0 && h > 0).then_some((w, h))
    }
    /// The emulator's state with its RNG (ALE's `cloneState(true)`,
    /// serialized) and the action the sticky-action rule repeats. `&self`
    /// as the other queries: the shim writes only the handle's own buffer.
    fn clone_state(&self) -> Option<(Vec<u8>, i32)> {
        let (mut data, mut len, mut last) = (std::ptr::null(), 0usize, 0 as c_int);
        // SAFETY: valid handle and out-pointers; on success `data` points at
        // `len` bytes the handle owns until its next call, copied at once.
        let rc = unsafe { qsd_ale_clone_state(self.ptr(), &mut data, &mut len, &mut last) };
        if rc != 0 || data.is_null() {
            return None;
        }
        // SAFETY: as above.
        let bytes = unsafe { std::slice::from_raw_parts(data, len) }.to_vec();
        Some((bytes, last))
    }
    fn restore_state(&mut self, data: &[u8], last: i32) -> bool {
        // SAFETY: valid handle; `data` holds `data.len()` bytes; the shim
        // range-checks the action and catches a malformed state.
        unsafe { qsd_ale_restore_state(self.ptr(), data.as_ptr(), data.len(), last) == 0 }
    }
    /// The game picture in colour (ALE's palette), for `qsd render`.
    fn screen_rgb(&mut self) -> Option<crate::render::Frame> {
        let (width, height) = self.screen_dims()?;
        let mut rgb = vec![0u8; 3 * width * height];
        // SAFETY: valid handle; `rgb` holds `rgb.len()` bytes and the shim checks the size.
        let n = unsafe { qsd_ale_screen_rgb(self.ptr(), rgb.as_mut_ptr(), rgb.len()) };
        let whole = usize::try_from(n).is_ok_and(|n| n == rgb.len());
        whole.then_some(crate::render::Frame { width, height, rgb })
    }
    fn screen_gray(&mut self, out: &mut [u8]) -> bool {
        // SAFETY: valid handle; `out` holds `out.len()` bytes and the shim checks the size.
        let n = unsafe { qsd_ale_screen_gray(self.ptr(), out.as_mut_ptr(), out.len()) };
        usize::try_from(n).is_ok_and(|n| n == out.len())
    }
}

/// Area-weighted downscaling along one axis: for each output index, the
/// source indices it covers and their weights (overlap / scale, summing to 1).
fn area_table(src: usize, dst: usize) -> Vec<Vec<(usize, f64)>> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|i| {
            let (lo, hi) = (i as f64 * scale, (i + 1) as f64 * scale);
            let mut w = Vec::new();
            let mut j = lo.floor() as usize;
            while (j as f64) < hi && j < src {
                let overlap = hi.min((j + 1) as f64) - lo.max(j as f64);
                if overlap > 1e-12 {
                    w.push((j, overlap / scale));
                }
                j += 1;
            }
            w
        })
        .collect()
}

/// Taps per output pixel in [`AreaResize`]: enough for ALE's 210×160 → 84×84
/// (at most 3 source pixels per axis); unused taps have weight 0.
const TAPS: usize = 4;

/// One axis of [`area_table`] as fixed-width taps: source indices (in
/// range) and weights, zero-padded.
fn fixed_taps(src: usize, dst: usize) -> (Vec<[usize; TAPS]>, Vec<[f64; TAPS]>) {
    area_table(src, dst)
        .into_iter()
        .map(|w| {
            let (mut idx, mut wt) = ([0usize; TAPS], [0.0; TAPS]);
            let last = w.last().map_or(0, |x| x.0);
            for k in 0..TAPS {
                match w.get(k) {
                    Some(&(j, v)) => (idx[k], wt[k]) = (j, v),
                    None => idx[k] = last,
                }
            }
            (idx, wt)
        })
        .unzip()
}

/// 2-D area resize of a `height × width` byte image to `SIZE × SIZE`
/// (separable: a vertical pass, then a horizontal one).
struct AreaResize {
    width: usize,
    row_idx: Vec<[usize; TAPS]>,
    row_w: Vec<[f64; TAPS]>,
    col_idx: Vec<[usize; TAPS]>,
    col_w: Vec<[f64; TAPS]>,
    /// Vertical pass: `SIZE × width`.
    tmp: Vec<f64>,
}

impl AreaResize {
    fn new(height: usize, width: usize) -> Self {
        let (row_idx, row_w) = fixed_taps(height, SIZE);
        let (col_idx, col_w) = fixed_taps(width, SIZE);
        assert!(
            area_table(height, SIZE).iter().all(|w| w.len() <= TAPS)
                && area_table(width, SIZE).iter().all(|w| w.len() <= TAPS),
            "screen too large for {TAPS} taps"
        );
        AreaResize {
            width,
            row_idx,
            row_w,
            col_idx,
            col_w,
            tmp: vec![0.0; SIZE * width],
        }
    }
    fn apply(&mut self, src: &[u8], out: &mut [u8]) {
        let w = self.width;
        // Vertical pass on whole rows (contiguous, vectorizes): SIZE × width.
        for ((tmp, idx), wt) in self
            .tmp
            .chunks_exact_mut(w)
            .zip(&self.row_idx)
            .zip(&self.row_w)
        {
            tmp.fill(0.0);
            for k in 0..TAPS {
                let row = &src[idx[k] * w..(idx[k] + 1) * w];
                for (t, &p) in tmp.iter_mut().zip(row) {
                    *t += wt[k] * f64::from(p);
                }
            }
        }
        // Horizontal pass: SIZE × SIZE.
        for (o, tmp) in out.chunks_exact_mut(SIZE).zip(self.tmp.chunks_exact(w)) {
            for ((o, idx), wt) in o.iter_mut().zip(&self.col_idx).zip(&self.col_w) {
                let mut v = 0.0;
                for k in 0..TAPS {
                    v += wt[k] * tmp[idx[k]];
                }
                *o = v.round_ties_even().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// An ALE game with DQN preprocessing; see the module docs.
pub struct Atari {
    game: Game,
    ale: Ale,
    rom: CString,
    /// The minimal action set, as ALE ids.
    actions: Vec<usize>,
    max_steps: Option<usize>,
    steps: usize,
    live: bool,
    /// The grayscale screens after the last and the second-to-last frame.
    screens: [Vec<u8>; 2],
    resize: AreaResize,
    /// The frame stack, a ring of `STACK` 84×84 frames; `head` is the oldest.
    stack: Vec<u8>,
    head: usize,
    ram: [u8; RAM_SIZE],
}

fn backend(game: Game, what: &str) -> EnvError {
    EnvError::Backend {
        id: game.id().into(),
        message: format!("ALE call failed: {what}"),
    }
}

/// The constructor `env::make` registers for each game id.
pub fn make(id: &str, opts: &EnvOptions) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(Atari::new(id, opts)?))
}

impl Atari {
    /// The env for `id` (`atari/ms_pacman`, …); `env::make` returns it boxed.
    pub fn new(id: &str, opts: &EnvOptions) -> Result<Self, EnvError> {
        let game = Game::from_id(id).ok_or_else(|| EnvError::UnknownEnv {
            id: id.into(),
            suggestion: None,
        })?;
        opts.only(id, &["max_episode_steps", "sticky", "full_action_space"])?;
        let sticky = opts.sticky.unwrap_or(0.25);
        if !(0.0..=1.0).contains(&sticky) {
            return Err(EnvError::InvalidOption {
                id: id.into(),
                option: "sticky",
                message: format!("{sticky} is not a probability in [0, 1]"),
            });
        }
        if opts.max_episode_steps == Some(0) {
            return Err(EnvError::InvalidOption {
                id: id.into(),
                option: "max_episode_steps",
                message: "must be at least 1".into(),
            });
        }
        let path = roms_dir().join(game.rom());
        if !path.is_file() {
            return Err(EnvError::MissingRom {
                id: id.into(),
                path: path.display().to_string(),
            });
        }
        let rom =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| EnvError::Backend {
                id: id.into(),
                message: format!("ROM path {} contains a NUL byte", path.display()),
            })?;
        let mut ale = Ale::new().ok_or_else(|| backend(game, "create ALEInterface"))?;
        let ok = ale.set_int("random_seed", 0)
            && ale.set_float("repeat_action_probability", sticky as f32)
            && ale.set_int("frame_skip", 1)
            && ale.set_int("max_num_frames_per_episode", MAX_FRAMES);
        if !ok {
            return Err(backend(game, "settings"));
        }
        ale.load_rom(&rom).map_err(|m| EnvError::Backend {
            id: id.into(),
            message: format!("loading {}: {m}", path.display()),
        })?;
        let actions = if opts.full_action_space == Some(true) {
            (0..crate::schema::builtins::ALE_ACTIONS.len()).collect()
        } else {
            ale.minimal_actions()
                .ok_or_else(|| backend(game, "minimal action set"))?
        };
        let (w, h) = ale
            .screen_dims()
            .ok_or_else(|| backend(game, "screen size"))?;
        Ok(Atari {
            game,
            ale,
            rom,
            actions,
            max_steps: opts.max_episode_steps,
            steps: 0,
            live: false,
            screens: [vec![0; w * h], vec![0; w * h]],
            resize: AreaResize::new(h, w),
            stack: vec![0; STACK * SIZE * SIZE],
            head: 0,
            ram: [0; RAM_SIZE],
        })
    }

    /// The action set as ALE ids (the minimal set, or all 18 with
    /// `full_action_space`): action `i` plays ALE id `ale_actions()[i]`.
    pub fn ale_actions(&self) -> &[usize] {
        &self.actions
    }

    /// The console RAM after the last step or reset.
    pub fn ram(&self) -> &[u8; RAM_SIZE] {
        &self.ram
    }

    /// The emulator frames played in this episode (ALE's episode frame number).
    pub fn episode_frame(&self) -> Option<i32> {
        self.ale.episode_frame()
    }

    /// Max-pools the two screens, resizes, and pushes onto the stack.
    fn push_frame(&mut self) {
        let [a, b] = &mut self.screens;
        for (x, y) in a.iter_mut().zip(b.iter()) {
            *x = (*x).max(*y);
        }
        let n = SIZE * SIZE;
        let slot = &mut self.stack[self.head * n..(self.head + 1) * n];
        self.resize.apply(&self.screens[0], slot);
        self.head = (self.head + 1) % STACK;
    }

    fn obs(&self) -> Vec<f64> {
        let n = SIZE * SIZE;
        let mut out = Vec::with_capacity(STACK * n);
        for k in 0..STACK {
            let f = (self.head + k) % STACK;
            out.extend(self.stack[f * n..(f + 1) * n].iter().map(|&v| f64::from(v)));
        }
        out
    }
}

impl Env for Atari {
    fn id(&self) -> &str {
        self.game.id()
    }
    fn schema(&self) -> Schema {
        schema::builtin("atari").unwrap_or_else(|| Schema {
            name: "atari".into(),
            streams: vec![],
        })
    }
    fn action_space(&self) -> Space {
        Space::Discrete {
            names: self
                .actions
                .iter()
                .map(|&a| ALE_ACTIONS[a].to_string())
                .collect(),
        }
    }
    fn observation_space(&self) -> Space {
        let n = STACK * SIZE * SIZE;
        Space::Box {
            low: vec![0.0; n],
            high: vec![255.0; n],
        }
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        let game = self.game;
        self.live = false;
        if let Some(s) = seed {
            let s = (s & 0x7fff_ffff) as i32;
            if !self.ale.set_int("random_seed", s) {
                return Err(backend(game, "set random_seed"));
            }
            self.ale
                .load_rom(&self.rom)
                .map_err(|m| EnvError::Backend {
                    id: game.id().into(),
                    message: format!("reloading the ROM: {m}"),
                })?;
        }
        if !self.ale.reset() {
            return Err(backend(game, "reset_game"));
        }
        if !self.ale.screen_gray(&mut self.screens[0]) || !self.ale.ram(&mut self.ram) {
            return Err(backend(game, "screen or RAM"));
        }
        self.screens[1].fill(0);
        self.push_frame();
        let n = SIZE * SIZE;
        let last = (self.head + STACK - 1) % STACK;
        let frame = self.stack[last * n..(last + 1) * n].to_vec();
        for chunk in self.stack.chunks_exact_mut(n) {
            chunk.copy_from_slice(&frame);
        }
        self.head = 0;
        self.steps = 0;
        self.live = true;
        Ok(self.obs())
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let game = self.game;
        super::ensure_live(self.live, game.id())?;
        let a = discrete_action(game.id(), action, self.actions.len())?;
        let ale_id = self.actions[a];
        // A failed emulator call leaves the episode unusable until reset.
        self.live = false;
        let mut reward = 0i64;
        for k in 0..FRAME_SKIP {
            let r = self.ale.act(ale_id).ok_or_else(|| backend(game, "act"))?;
            reward += i64::from(r);
            let slot = match k {
                _ if k == FRAME_SKIP - 2 => Some(1),
                _ if k == FRAME_SKIP - 1 => Some(0),
                _ => None,
            };
            if let Some(i) = slot {
                if !self.ale.screen_gray(&mut self.screens[i]) {
                    return Err(backend(game, "screen"));
                }
            }
        }
        self.push_frame();
        let terminated = self
            .ale
            .flag(qsd_ale_game_over)
            .ok_or_else(|| backend(game, "game_over"))?;
        let ale_truncated = self
            .ale
            .flag(qsd_ale_truncated)
            .ok_or_else(|| backend(game, "game_truncated"))?;
        let lives = self.ale.lives().ok_or_else(|| backend(game, "lives"))?;
        if !self.ale.ram(&mut self.ram) {
            return Err(backend(game, "RAM"));
        }
        self.steps += 1;
        let truncated = ale_truncated || self.max_steps.is_some_and(|m| self.steps >= m);
        self.live = !(terminated || truncated);
        Ok(Step {
            obs: self.obs(),
            reward: reward as f64,
            terminated,
            truncated,
            info: vec![
                ("action", StreamValue::Id(ale_id as i64)),
                ("lives", StreamValue::Number(f64::from(lives))),
                (
                    "ram",
                    StreamValue::Vector(self.ram.iter().map(|&b| f64::from(b)).collect()),
                ),
            ],
        })
    }

    /// ALE's state (see [`Ale::clone_state`]) and this wrapper's: step count,
    /// the two last screens, the frame stack and its head, the RAM copy.
    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        let game = self.game;
        Some(
            self.ale
                .screen_rgb()
                .ok_or_else(|| backend(game, "RGB screen")),
        )
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let (ale, last) = self.ale.clone_state()?;
        let mut w = StateWriter::new(self.game.id(), STATE_VERSION);
        w.usize(self.max_steps.unwrap_or(0))
            .usize(self.actions.len());
        for &a in &self.actions {
            w.usize(a);
        }
        w.usize(self.steps).bool(self.live).usize(self.head);
        w.bytes(&self.screens[0])
            .bytes(&self.screens[1])
            .bytes(&self.stack);
        w.bytes(&self.ram).bytes(&ale).u64(last as u64);
        Some(w.finish())
    }

    fn load_state(&mut self, state: &[u8]) -> Result<(), EnvError> {
        let id = self.game.id();
        let mut r = StateReader::open(state, id, STATE_VERSION)?;
        r.expect_usize("max_episode_steps", self.max_steps.unwrap_or(0))?;
        r.expect_usize("actions", self.actions.len())?;
        for &a in &self.actions {
            r.expect_usize("an action", a)?;
        }
        let (steps, live, head) = (r.usize()?, r.bool()?, r.usize()?);
        let screens = [r.bytes()?.to_vec(), r.bytes()?.to_vec()];
        let stack = r.bytes()?.to_vec();
        let ram: [u8; RAM_SIZE] = r
            .bytes()?
            .try_into()
            .map_err(|_| r.invalid("a RAM of another size".into()))?;
        let (ale, last) = (r.bytes()?, r.u64()?);
        r.finish()?;
        let sizes_fit = screens.iter().all(|s| s.len() == self.screens[0].len())
            && stack.len() == self.stack.len()
            && head < STACK;
        if !sizes_fit {
            return Err(super::saved::state_error(
                id,
                "holds screens of another size".into(),
            ));
        }
        let last = i32::try_from(last).unwrap_or(-1);
        if !self.ale.restore_state(ale, last) {
            return Err(super::saved::state_error(
                id,
                "ALE refused the emulator state".into(),
            ));
        }
        (self.steps, self.live, self.head) = (steps, live, head);
        (self.screens, self.stack, self.ram) = (screens, stack, ram);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_tables_sum_to_one() {
        for (src, dst) in [(210, 84), (160, 84), (168, 84)] {
            for w in area_table(src, dst) {
                let s: f64 = w.iter().map(|x| x.1).sum();
                assert!((s - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn area_resize_averages() {
        // Integer factor 2: each output pixel is the mean of a 2×2 block.
        let mut r = AreaResize::new(168, 168);
        let src: Vec<u8> = (0..168 * 168)
            .map(|i| ((i / 168) % 2 * 100 + (i % 168) % 2 * 50) as u8)
            .collect();
        let mut out = vec![0u8; SIZE * SIZE];
        r.apply(&src, &mut out);
        assert!(out.iter().all(|&v| v == 75)); // (0 + 50 + 100 + 150) / 4
                                               // A constant image stays constant at ALE's size.
        let mut r = AreaResize::new(210, 160);
        r.apply(&vec![37u8; 210 * 160], &mut out);
        assert!(out.iter().all(|&v| v == 37));
    }
}
