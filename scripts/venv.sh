# Sourced by the scripts that read or write MCAP with the independent Python packages: makes (once) the
# venv under target/ with PyPI `mcap` and `mcap-ros2-support`, pinned, and sets $venv to it.
venv=target/interop-venv
if [[ ! -x $venv/bin/python ]] || ! $venv/bin/python -c 'import mcap, mcap_ros2' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check mcap==1.6.0 mcap-ros2-support==0.6.0
fi
