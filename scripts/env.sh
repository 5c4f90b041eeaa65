# Source this to point cargo at the native dependencies in the cache (absolute paths, so that
# build fingerprints are the same for every clone and cached build outputs stay valid).
# Usage: source scripts/env.sh
_beed_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
. "$_beed_root/scripts/deps.env"
export BEED_CACHE="${BEED_CACHE:-$HOME/.cache/beed}"
export MUJOCO_DYNAMIC_LINK_DIR="$BEED_CACHE/mujoco-$MUJOCO_VERSION/lib"
if [ "${BEED_GPU:-0}" = 1 ]; then
  export LIBTORCH="$BEED_CACHE/libtorch-$TORCH_VERSION-cuda/torch"
else
  export LIBTORCH="$BEED_CACHE/libtorch-$TORCH_VERSION-cpu/torch"
fi
# llvmpipe renders on the calling thread instead of starting its own pool (2 cores are shared with libtorch).
export LP_NUM_THREADS="${LP_NUM_THREADS:-0}"
# Headless rendering through EGL, never an X server.
export MUJOCO_GL="${MUJOCO_GL:-egl}"
unset _beed_root
