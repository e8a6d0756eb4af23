// A thin C interface over ALE 0.12.1's C++ `ale::ALEInterface`, for the
// `atari` feature (src/env/atari.rs binds it with hand-written `extern "C"`
// declarations). Built by build.rs together with the ALE sources that
// scripts/setup.sh extracts from the ale-py 0.12.1 sdist.
//
// Every entry point catches C++ exceptions (none crosses into Rust), checks
// its pointers, and reports failure by return value. ALE calls std::exit on
// a ROM it cannot wrap, so qsd_ale_load_rom checks the ROM with
// ALEInterface::isSupportedROM first.
//
// ALE is GPL-2.0-only; a binary linking this is distributed under GPL-2.0.

#include <cstdint>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include "ale/ale_interface.hpp"
#include "ale/common/Log.hpp"

namespace {

struct Handle {
  ale::ALEInterface ale;
  std::vector<unsigned char> gray;
  // The last qsd_ale_clone_state's bytes (valid until the next call).
  std::string saved;
  bool loaded = false;
};

// The sticky-action memory (the action the last frame played) is a private
// member of StellaEnvironment, outside ALEState, and an exact restore needs
// it. An explicit instantiation may name a private member ([temp.spec]:
// access is not checked there), the standard-conforming way to reach it
// without editing ALE's sources.
struct PlayerAAction {
  using type = ale::Action ale::StellaEnvironment::*;
  friend type member(PlayerAAction);
};
template <typename Tag, typename Tag::type M>
struct Reach {
  friend typename Tag::type member(Tag) { return M; }
};
template struct Reach<PlayerAAction, &ale::StellaEnvironment::m_player_a_action>;

void write_err(char* err, size_t cap, const std::string& msg) {
  if (err == nullptr || cap == 0) return;
  size_t n = msg.size() < cap - 1 ? msg.size() : cap - 1;
  std::memcpy(err, msg.data(), n);
  err[n] = '\0';
}

// Runs `f` on a handle with a loaded ROM: -1 for a null or unloaded handle
// or any C++ exception, which must not unwind into Rust.
template <typename F>
int guarded(void* h, F f) {
  Handle* s = static_cast<Handle*>(h);
  if (s == nullptr || !s->loaded) return -1;
  try {
    return f(*s);
  } catch (...) {
    return -1;
  }
}

}  // namespace

extern "C" {

// Quiet ALE's stderr logging (0 info, 1 warning, 2 error).
void qsd_ale_set_logger(int mode) {
  ale::Logger::setMode(mode <= 0 ? ale::Logger::Info
                       : mode == 1 ? ale::Logger::Warning
                                   : ale::Logger::Error);
}

// A new interface, or null on failure.
void* qsd_ale_new(void) {
  try {
    return new Handle();
  } catch (...) {
    return nullptr;
  }
}

void qsd_ale_free(void* h) { delete static_cast<Handle*>(h); }

int qsd_ale_set_int(void* h, const char* key, int value) {
  if (h == nullptr || key == nullptr) return -1;
  try {
    static_cast<Handle*>(h)->ale.setInt(key, value);
    return 0;
  } catch (...) {
    return -1;
  }
}

int qsd_ale_set_float(void* h, const char* key, float value) {
  if (h == nullptr || key == nullptr) return -1;
  try {
    static_cast<Handle*>(h)->ale.setFloat(key, value);
    return 0;
  } catch (...) {
    return -1;
  }
}

// Loads (or reloads, applying the settings set since) a ROM. 0 on success;
// -1 with a message in `err` otherwise.
int qsd_ale_load_rom(void* h, const char* path, char* err, size_t err_cap) {
  if (h == nullptr || path == nullptr) {
    write_err(err, err_cap, "null argument");
    return -1;
  }
  Handle* s = static_cast<Handle*>(h);
  try {
    if (!ale::ALEInterface::isSupportedROM(path).has_value()) {
      write_err(err, err_cap,
                std::string("not a ROM ALE 0.12.1 supports (MD5 mismatch): ") + path);
      return -1;
    }
    s->ale.loadROM(path);
    s->loaded = true;
    return 0;
  } catch (const std::exception& e) {
    write_err(err, err_cap, e.what());
  } catch (...) {
    write_err(err, err_cap, "unknown C++ exception");
  }
  s->loaded = false;
  return -1;
}

int qsd_ale_reset(void* h) {
  return guarded(h, [](Handle& s) {
    s.ale.reset_game();
    return 0;
  });
}

// One emulator frame (ALE's own frame_skip is left at 1). 0 on success.
int qsd_ale_act(void* h, int action, int* reward) {
  if (reward == nullptr || action < 0 || action >= PLAYER_A_MAX) return -1;
  return guarded(h, [&](Handle& s) {
    *reward = static_cast<int>(s.ale.act(static_cast<ale::Action>(action)));
    return 0;
  });
}

// 1 game over (terminal, not counting truncation), 0 not, -1 error.
int qsd_ale_game_over(void* h) {
  return guarded(h, [](Handle& s) { return s.ale.game_over(false) ? 1 : 0; });
}

// 1 truncated by max_num_frames_per_episode, 0 not, -1 error.
int qsd_ale_truncated(void* h) {
  return guarded(h, [](Handle& s) { return s.ale.game_truncated() ? 1 : 0; });
}

int qsd_ale_lives(void* h) {
  return guarded(h, [](Handle& s) { return s.ale.lives(); });
}

int qsd_ale_episode_frame(void* h) {
  return guarded(h, [](Handle& s) { return s.ale.getEpisodeFrameNumber(); });
}

// Writes up to `cap` ALE ids of the minimal action set; returns how many
// there are (which may exceed `cap`), or -1.
int qsd_ale_minimal_actions(void* h, int* out, int cap) {
  if (out == nullptr || cap < 0) return -1;
  return guarded(h, [&](Handle& s) {
    ale::ActionVect v = s.ale.getMinimalActionSet();
    for (size_t i = 0; i < v.size() && i < static_cast<size_t>(cap); ++i)
      out[i] = static_cast<int>(v[i]);
    return static_cast<int>(v.size());
  });
}

// Copies the console RAM (128 bytes) if it fits in `cap`; returns its size or -1.
int qsd_ale_ram(void* h, unsigned char* out, int cap) {
  if (out == nullptr) return -1;
  return guarded(h, [&](Handle& s) {
    const ale::ALERAM& ram = s.ale.getRAM();
    int n = static_cast<int>(ram.size());
    if (n > cap) return -1;
    std::memcpy(out, ram.array(), static_cast<size_t>(n));
    return n;
  });
}

// Screen size; 0 on success.
int qsd_ale_screen_dims(void* h, int* width, int* height) {
  if (width == nullptr || height == nullptr) return -1;
  return guarded(h, [&](Handle& s) {
    const ale::ALEScreen& screen = s.ale.getScreen();
    *width = static_cast<int>(screen.width());
    *height = static_cast<int>(screen.height());
    return 0;
  });
}

// The grayscale screen (row-major, height x width bytes) if it fits in
// `cap`; returns the byte count or -1.
int qsd_ale_screen_gray(void* h, unsigned char* out, size_t cap) {
  if (out == nullptr) return -1;
  return guarded(h, [&](Handle& s) {
    const ale::ALEScreen& screen = s.ale.getScreen();
    size_t n = screen.width() * screen.height();
    if (n > cap) return -1;
    s.gray.resize(n);
    s.ale.getScreenGrayscale(s.gray);
    std::memcpy(out, s.gray.data(), n);
    return static_cast<int>(n);
  });
}

// The RGB screen (row-major, height x width x 3 bytes, ALE's NTSC
// palette) if it fits in `cap`, for `qsd render`; the byte count or -1.
int qsd_ale_screen_rgb(void* h, unsigned char* out, size_t cap) {
  if (out == nullptr) return -1;
  return guarded(h, [&](Handle& s) {
    const ale::ALEScreen& screen = s.ale.getScreen();
    size_t n = 3 * screen.width() * screen.height();
    if (n > cap) return -1;
    std::vector<unsigned char> rgb(n);
    s.ale.getScreenRGB(rgb);
    std::memcpy(out, rgb.data(), n);
    return static_cast<int>(n);
  });
}

// The emulator's whole state with its RNG (ALEState::serialize of
// cloneState(true)) and the sticky-action memory: `*data` points at
// `*len` bytes owned by the handle until the next call. 0 on success.
int qsd_ale_clone_state(void* h, const unsigned char** data, size_t* len, int* last_action) {
  if (data == nullptr || len == nullptr || last_action == nullptr) return -1;
  return guarded(h, [&](Handle& s) {
    s.saved = s.ale.cloneState(true).serialize();
    *data = reinterpret_cast<const unsigned char*>(s.saved.data());
    *len = s.saved.size();
    *last_action = static_cast<int>((*s.ale.environment).*member(PlayerAAction{}));
    return 0;
  });
}

// Puts back a qsd_ale_clone_state. 0 on success.
int qsd_ale_restore_state(void* h, const unsigned char* data, size_t len, int last_action) {
  if (data == nullptr || last_action < 0 || last_action >= PLAYER_A_MAX) return -1;
  return guarded(h, [&](Handle& s) {
    ale::ALEState state(std::string(reinterpret_cast<const char*>(data), len));
    s.ale.restoreState(state);
    (*s.ale.environment).*member(PlayerAAction{}) = static_cast<ale::Action>(last_action);
    return 0;
  });
}

}  // extern "C"
