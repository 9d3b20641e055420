# Sourced by tools/demo and tools/test: the one configuration of build/, so that
# running both in a fresh clone builds once. Warnings are errors, as in CI (the
# supported compiler is Debian's g++ 12).
#   configure_build DIR [cmake options...]
configure_build() {
  local dir=$1
  shift
  local launcher=()
  if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
  # Ninja (tools/setup-deps installs it) starts a target's compiles before the libraries it
  # links are linked, which keeps both cores busy; a tree configured before keeps its generator.
  local generator=()
  if [[ ! -f "$dir/CMakeCache.txt" ]] && command -v ninja >/dev/null; then generator=(-G Ninja); fi
  local log
  log=$(mktemp)
  cmake -S . -B "$dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DHILSTAND_WERROR=ON "${launcher[@]}" "$@" >"$log" 2>&1 || {
    cat "$log" >&2
    rm -f "$log"
    exit 1
  }
  rm -f "$log"
}
