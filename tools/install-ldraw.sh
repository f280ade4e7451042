#!/bin/sh
# The LDraw part library (LDraw's own convention: $LDRAWDIR).  Order:
#   1. $LDRAWDIR, when it holds LDConfig.ldr;
#   2. a system library (Debian's ldraw-parts at /usr/share/ldraw);
#   3. otherwise fetch Debian's ldraw-parts .deb (non-free section) with a private apt configuration
#      under DEST/.apt and unpack it into DEST (default .venv/share/ldraw) with dpkg-deb -x.
#      No root, no system file changed: the private configuration lives and dies in DEST/.apt.
# Prints the library's path on success.  Without apt-get/dpkg-deb it says how to get the library and exits 1.
set -e
DEST=${1:-.venv/share/ldraw}
if [ -n "$LDRAWDIR" ] && [ -f "$LDRAWDIR/LDConfig.ldr" ]; then echo "$LDRAWDIR"; exit 0; fi
if [ -f "$DEST/LDConfig.ldr" ]; then echo "$DEST"; exit 0; fi
if [ -f /usr/share/ldraw/LDConfig.ldr ]; then echo /usr/share/ldraw; exit 0; fi
if ! command -v apt-get >/dev/null 2>&1 || ! command -v dpkg-deb >/dev/null 2>&1; then
  echo "waldo: no LDraw part library: set LDRAWDIR to one (https://library.ldraw.org, complete.zip) or install Debian's ldraw-parts" >&2
  exit 1
fi
echo "waldo: fetching the LDraw part library (Debian ldraw-parts, 48 MB) into $DEST" >&2
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK/parts.d" "$WORK/lists/partial" "$WORK/cache/archives/partial" "$WORK/deb"
cat > "$WORK/parts.d/ldraw.sources" <<SRC
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm
Components: non-free
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
APT="-o Dir::Etc::sourcelist=/dev/null -o Dir::Etc::sourceparts=$WORK/parts.d -o Dir::State::Lists=$WORK/lists -o Dir::Cache=$WORK/cache -o Debug::NoLocking=1 -o APT::Sandbox::User=root -qq"
apt-get $APT update >/dev/null
(cd "$WORK/deb" && apt-get $APT download ldraw-parts >/dev/null)
dpkg-deb -x "$WORK"/deb/ldraw-parts_*.deb "$WORK/x"
mkdir -p "$(dirname "$DEST")"
rm -rf "$DEST.partial"
mv "$WORK/x/usr/share/ldraw" "$DEST.partial"
mv "$DEST.partial" "$DEST"
echo "$DEST"
