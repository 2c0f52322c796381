#include "temporary_file.h"

#include <atomic>
#include <csignal>
#include <cstring>

#include <unistd.h>

#include "xcv/offline/tool_checks.h"

namespace xcv::offline {
namespace {

// The registered paths, NUL-terminated; slot i valid while `g_registered[i]` is 1. Written
// only outside the handler, read only inside it.
char g_path[ScopedTemporaryFile::kSlots][4096];
volatile std::sig_atomic_t g_registered[ScopedTemporaryFile::kSlots] = {};

void RemoveAndDie(int sig) {
  std::atomic_signal_fence(std::memory_order_acquire);  // the paths before their flags
  for (int i = 0; i < ScopedTemporaryFile::kSlots; ++i) {
    if (g_registered[i] != 0) ::unlink(g_path[i]);  // async-signal-safe
  }
  std::signal(sig, SIG_DFL);
  std::raise(sig);  // die of the signal, as without the handler
}

}  // namespace

ScopedTemporaryFile::ScopedTemporaryFile(const std::string& path) noexcept {
  if (path.size() >= sizeof(g_path[0])) return;
  for (int i = 0; i < kSlots; ++i) {
    if (g_registered[i] != 0) continue;
    std::memcpy(g_path[i], path.c_str(), path.size() + 1);
    std::atomic_signal_fence(std::memory_order_release);  // the path is written before the flag
    g_registered[i] = 1;
    slot_ = i;
    return;
  }
}

ScopedTemporaryFile::~ScopedTemporaryFile() {
  if (slot_ >= 0) g_registered[slot_] = 0;
}

void RemoveTemporaryFilesOnSignal() {
  struct sigaction sa {};
  sa.sa_handler = RemoveAndDie;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGPIPE}) ::sigaction(sig, &sa, nullptr);
}

}  // namespace xcv::offline
