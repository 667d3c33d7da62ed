# Sourced by the scripts: installs the Debian 12 packages the project needs, once.
# Idempotent: only missing packages are installed, and apt is not touched otherwise.
bboxpred_packages=(build-essential cmake libeigen3-dev nlohmann-json3-dev libcli11-dev doctest-dev
  libbenchmark-dev python3 python3-numpy python3-scipy python3-matplotlib python3-torch python3-jinja2
  pybind11-dev python3-pybind11 python3-pytest python3-setuptools python3-venv python3-pip
  python3-sklearn python3-distributed)

# ensure_packages P...: installs those of the Debian packages P that are missing.
ensure_packages() {
  local p missing=() sudo=
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "installing: ${missing[*]}"
  [ "$(id -u)" -eq 0 ] || sudo=sudo
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
}
ensure_deps() { ensure_packages "${bboxpred_packages[@]}"; }
