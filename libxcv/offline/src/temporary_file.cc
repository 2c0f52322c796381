#include "temporary_file.h"

#include <csignal>
#include <cstring>

#include <unistd.h>

#include "xcv/offline/tool_checks.h"

namespace xcv::offline {
namespace {

// The registered path, NUL-terminated; valid while `g_registered` is 1. Written only outside
// the handler, read only inside it.
char g_path[4096];
volatile std::sig_atomic_t g_registered = 0;

void RemoveAndDie(int sig) {
  if (g_registered != 0) ::unlink(g_path);  // async-signal-safe
  std::signal(sig, SIG_DFL);
  std::raise(sig);  // die of the signal, as without the handler
}

}  // namespace

ScopedTemporaryFile::ScopedTemporaryFile(const std::string& path) noexcept {
  if (g_registered != 0 || path.size() >= sizeof(g_path)) return;
  std::memcpy(g_path, path.c_str(), path.size() + 1);
  g_registered = 1;
  registered_ = true;
}

ScopedTemporaryFile::~ScopedTemporaryFile() {
  if (registered_) g_registered = 0;
}

void RemoveTemporaryFilesOnSignal() {
  struct sigaction sa {};
  sa.sa_handler = RemoveAndDie;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGPIPE}) ::sigaction(sig, &sa, nullptr);
}

}  // namespace xcv::offline
