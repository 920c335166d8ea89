# Set up bladeseg on a fresh Debian/Ubuntu machine (system packages, the package
# and its test extras):
#
#     source scripts/setup.sh      # from the top of the repository; bash or zsh
#
# Sourced, it leaves the shell ready: when the Python refuses system-wide pip
# installs (a stock Debian/Ubuntu Python, PEP 668) it installs into .venv and
# activates it here, so `bladeseg` and `python3 -m pytest` work at once (in a new
# shell: `source .venv/bin/activate`). Run as `bash scripts/setup.sh` it installs
# the same way and says what to activate. The work is done by scripts/install.sh
# in a child shell, so a failure never closes yours. PYTHON=... picks the Python.
if [ -n "${BASH_SOURCE:-}" ]; then
  _bladeseg_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
elif [ -n "${ZSH_VERSION:-}" ]; then
  _bladeseg_dir=$(cd "$(dirname "${(%):-%x}")/.." && pwd -P)
else
  _bladeseg_dir=$(pwd -P)
fi
if _bladeseg_py=$(bash "$_bladeseg_dir/scripts/install.sh"); then
  _bladeseg_py=${_bladeseg_py##*$'\n'}  # its last line: the environment it installed into
  case "$_bladeseg_py" in
    "$_bladeseg_dir"/.venv)
      if [ "${VIRTUAL_ENV:-}" != "$_bladeseg_dir/.venv" ]; then
        if (return 0 2>/dev/null); then
          . "$_bladeseg_dir/.venv/bin/activate"
          echo "bladeseg: the virtual environment .venv is active in this shell" >&2
        else
          echo "bladeseg: installed into .venv; activate it: source .venv/bin/activate" >&2
        fi
      fi;;
  esac
  unset _bladeseg_dir _bladeseg_py
  true
else
  unset _bladeseg_dir _bladeseg_py
  echo "bladeseg: set-up failed (see the messages above)" >&2
  false
fi
