# Sourced by the scripts (POSIX sh): the tools' Python, Debian's /usr/bin/python3 (with numpy,
# torch, scipy: a pyenv shim on PATH may lack them), unless BBOXPRED_PYTHON or PYTHON names another.
BBOXPRED_PYTHON=${BBOXPRED_PYTHON:-${PYTHON:-/usr/bin/python3}}
export BBOXPRED_PYTHON
