#!/bin/sh
# Refetches the vendored uPlot (third_party/uplot/) from the npm registry and checks it: the
# tarball must have the pinned integrity, and with --check the committed files must equal it.
set -eu
VERSION=1.6.32
INTEGRITY=sha512-KIMVnG68zvu5XXUbC4LQEPnhwOxBuLyW1AHtpm6IKTXImkbLgkMy+jabjLgSLMasNuGGzQm/ep3tOkyTxpiQIw==
here=$(cd "$(dirname "$0")/.." && pwd)
dest="$here/third_party/uplot"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "uplot@$VERSION" >/dev/null)
got="sha512-$(openssl dgst -sha512 -binary "$tmp/uplot-$VERSION.tgz" | base64 -w0)"
if [ "$got" != "$INTEGRITY" ]; then
  echo "vendor_uplot: uplot-$VERSION.tgz has integrity $got, expected $INTEGRITY" >&2
  exit 1
fi
tar -xzf "$tmp/uplot-$VERSION.tgz" -C "$tmp"
if [ "${1:-}" = "--check" ]; then
  for f in dist/uPlot.iife.min.js dist/uPlot.min.css LICENSE; do
    cmp "$tmp/package/$f" "$dest/$(basename "$f")" || { echo "vendor_uplot: $dest/$(basename "$f") differs from the npm tarball" >&2; exit 1; }
  done
  echo "vendor_uplot: third_party/uplot matches uplot@$VERSION"
else
  cp "$tmp/package/dist/uPlot.iife.min.js" "$tmp/package/dist/uPlot.min.css" "$tmp/package/LICENSE" "$dest/"
  echo "vendor_uplot: copied uplot@$VERSION into $dest"
fi
