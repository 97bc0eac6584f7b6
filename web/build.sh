#!/usr/bin/env bash
# Builds the browser client into web/pkg: springlock-web for wasm32-unknown-unknown (release),
# then wasm-bindgen's JavaScript glue, then the page. Installs what it needs from the package
# registries: the rustup target, and wasm-bindgen-cli at exactly the version the crate is
# locked to (the two must match).
set -euo pipefail
cd "$(dirname "$0")/.."

version=$(cargo metadata --format-version 1 --locked \
  | python3 -c 'import json,sys; print(next(p["version"] for p in json.load(sys.stdin)["packages"] if p["name"] == "wasm-bindgen"))')
rustup target add wasm32-unknown-unknown >/dev/null 2>&1 \
  || rustup target list --installed | grep -qx wasm32-unknown-unknown
if [ "$(wasm-bindgen --version 2>/dev/null)" != "wasm-bindgen $version" ]; then
  echo "installing wasm-bindgen-cli $version (a few minutes, once)"
  # Its own lockfile first; a registry that lacks a version that lockfile names gets the
  # newest compatible dependencies instead.
  # (No TLS: the test runner's downloads are not needed, and rustls's build is the slowest.)
  cargo install --locked --no-default-features wasm-bindgen-cli --version "$version" \
    || cargo install --no-default-features wasm-bindgen-cli --version "$version"
fi

cargo build --locked --release -p springlock-web --target wasm32-unknown-unknown
rm -rf web/pkg
wasm-bindgen --target web --no-typescript --out-dir web/pkg \
  target/wasm32-unknown-unknown/release/springlock_web.wasm
cp web/static/index.html web/pkg/
echo "built web/pkg ($(du -sh web/pkg | cut -f1)); serve it with: cargo run --release -p client-demo -- web"
