#!/usr/bin/env bash
# System packages the project uses beyond Python: Mesa's EGL and OSMesa for headless rendering
# (srlvic.video and its test) and a C++ compiler for torch.compile's CPU backend (agent.compile).
# Installs only what is missing, through apt-get, as root or with sudo; elsewhere it says what is
# missing and carries on (only rendering and the compiled learner path need these).
set -euo pipefail
missing=()
for pkg in libegl1 libosmesa6 g++; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed" || missing+=("$pkg")
done
if [ "${#missing[@]}" -eq 0 ]; then
  echo "system packages: libegl1, libosmesa6 and g++ are installed" >&2
  exit 0
fi
echo "system packages: installing ${missing[*]} (apt-get, about a minute)" >&2
if ! command -v apt-get >/dev/null; then
  echo "warning: install ${missing[*]} (or their equivalents) with your package manager" >&2
  exit 0
fi
as_root=""
if [ "$(id -u)" -eq 0 ]; then as_root="env"; elif command -v sudo >/dev/null; then as_root="sudo"; fi
if [ -z "$as_root" ]; then
  echo "warning: ${missing[*]} missing and no root or sudo to install them" >&2
  exit 0
fi
echo "installing ${missing[*]} with apt-get (needs the network; a minute or two)..." >&2
"$as_root" apt-get update -qq && "$as_root" apt-get install -y -qq "${missing[@]}"
