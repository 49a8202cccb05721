#!/usr/bin/env bash
# deploy/rapid.service under a real systemd, on a machine whose PID 1 is not systemd: a Debian 12
# minbase (debootstrap) booted with its own systemd in new namespaces (pid, mount, network, cgroup,
# ...; a small nspawn), the daemon installed as docs/deploy.md says, then checked:
#   the unit starts (every hardening option on), plans (with a certificate) and serves the
#   dashboard; kill -9 of the daemon -> systemd starts it again, the race is still there;
#   512 connections are answered (LimitNOFILE, TasksMax); systemctl stop -> exit 0; a config
#   error (listen off loopback without a token) -> exit 2, not restarted.
#
#   sudo scripts/systemd_check.sh [--dir DIR] [--bin RAPID_BIN]
#
# Needs root (debootstrap, mounts, namespaces) and cgroup v1 or hybrid (what this VM has). The
# first run makes DIR (default /var/tmp/rapid-systemd-deb12; a few minutes, the network for
# apt). Prints ok/FAIL lines; exits non-zero on a failure. Not part of the default test run.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir=/var/tmp/rapid-systemd-deb12
bin="$repo/build/release/apps/rapid/rapid"
while [ $# -gt 0 ]; do
  case $1 in
  --dir) dir=$2; shift 2 ;;
  --bin) bin=$2; shift 2 ;;
  *) echo "usage: $0 [--dir DIR] [--bin RAPID_BIN]" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "needs root" >&2; exit 2; }
[ -x "$bin" ] || { echo "no rapid binary at $bin (build first)" >&2; exit 2; }

# 1. The machine: minbase, systemd, the binary's runtime libraries (the host's packages of them).
if [ ! -x "$dir/usr/bin/apt-get" ]; then
  mirror=$(sed -n 's/^URIs: *//p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -n1)
  [ -n "$mirror" ] || mirror=$(awk '/^deb /{print $2; exit}' /etc/apt/sources.list)
  debootstrap --variant=minbase bookworm "$dir" "$mirror" >&2
fi
cp /etc/resolv.conf "$dir/etc/resolv.conf"
libs=$(for l in $(ldd "$bin" | awk '/=>/{print $3}'); do dpkg -S "$(readlink -f "$l")" 2>/dev/null ||
         dpkg -S "$l" 2>/dev/null || true; done | cut -d: -f1 | sort -u | tr '\n' ' ')
chroot "$dir" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin DEBIAN_FRONTEND=noninteractive \
  bash -c "dpkg-query -W systemd dbus curl python3 $libs >/dev/null 2>&1 ||
           { apt-get update -qq && apt-get install -y -qq --no-install-recommends systemd dbus curl python3 $libs; }" >&2

# 2. Installed as docs/deploy.md says (DIR as the root).
install -m 0755 "$bin" "$dir/usr/local/bin/rapid"
mkdir -p "$dir/usr/local/share/rapid" && rm -rf "$dir/usr/local/share/rapid/web_static"
cp -r "$repo/web_static" "$dir/usr/local/share/rapid/"
install -D -m 0644 "$repo/deploy/rapid.json" "$dir/etc/rapid/rapid.json"
rm -f "$dir/etc/rapid/rapid.env"
install -m 0644 "$repo/deploy/rapid.service" "$dir/etc/systemd/system/rapid.service"
chroot "$dir" systemctl enable rapid >/dev/null 2>&1
for u in getty@tty1.service serial-getty@ttyS0.service console-getty.service; do
  ln -sf /dev/null "$dir/etc/systemd/system/$u"  # no gettys on the host's consoles
done
rm -rf "$dir/var/lib/private/rapid" "$dir/var/lib/rapid"

# 3. Boot: in a cgroup of its own (the root of its cgroup namespace), with /dev made by hand
# (devpts and /dev/ptmx too: PrivateDevices= needs them) and the root pivoted (mount
# namespacing needs / to be a mount point).
cg=rapid-systemd-check
inner=$(mktemp)
cat >"$inner" <<EOF
#!/bin/sh
set -e
R=$dir
mount --make-rprivate /
mount --bind \$R \$R
mount -t proc proc \$R/proc
mount -t sysfs -o ro sysfs \$R/sys
mount -t tmpfs -o mode=755 tmpfs \$R/sys/fs/cgroup
for c in systemd pids memory unified; do mkdir -p \$R/sys/fs/cgroup/\$c; done
mount -t cgroup -o none,name=systemd cgroup \$R/sys/fs/cgroup/systemd
mount -t cgroup -o pids cgroup \$R/sys/fs/cgroup/pids
mount -t cgroup -o memory cgroup \$R/sys/fs/cgroup/memory
mount -t cgroup2 cgroup2 \$R/sys/fs/cgroup/unified
mount -t tmpfs -o mode=755 tmpfs \$R/dev
for d in null zero full random urandom tty; do touch \$R/dev/\$d; mount --bind /dev/\$d \$R/dev/\$d; done
mkdir -p \$R/dev/pts \$R/dev/shm
mount -t devpts -o newinstance,ptmxmode=0666,mode=620 devpts \$R/dev/pts
ln -sf pts/ptmx \$R/dev/ptmx
ln -sf /proc/self/fd \$R/dev/fd
mount -t tmpfs tmpfs \$R/dev/shm
mount -t tmpfs tmpfs \$R/run
mount -t tmpfs tmpfs \$R/tmp
mkdir -p \$R/oldroot
cd \$R
pivot_root . oldroot
umount -l /oldroot
exec env -i container=rapid-check PATH=/usr/sbin:/usr/bin:/sbin:/bin /lib/systemd/systemd --system
EOF
chmod +x "$inner"
for c in systemd pids memory unified; do mkdir -p "/sys/fs/cgroup/$c/$cg"; done
log=$(mktemp)
sh -c "for c in systemd pids memory unified; do echo \$\$ > /sys/fs/cgroup/\$c/$cg/cgroup.procs; done
       exec unshare --fork --pid --mount --uts --ipc --net --cgroup $inner" >"$log" 2>&1 &
outer=$!
cleanup() {
  if [ -n "${init:-}" ] && [ "$(cat "/proc/$init/comm" 2>/dev/null)" = systemd ]; then
    kill -9 "$init"  # the container's PID 1: its whole pid namespace goes with it
  fi
  wait "$outer" 2>/dev/null || true
  for c in systemd pids memory unified; do
    find "/sys/fs/cgroup/$c/$cg" -depth -type d -exec rmdir {} \; 2>/dev/null || true
  done
  rm -f "$inner" "$log"
}
trap cleanup EXIT
init=""
for _ in $(seq 1 100); do
  init=$(pgrep -P "$outer" -x systemd 2>/dev/null || true)  # sh execs unshare, which forks it
  [ -n "$init" ] && break
  sleep 0.1
done
[ -n "$init" ] || { echo "systemd did not start: $(cat "$log")" >&2; exit 1; }
inside() { nsenter -t "$init" -m -u -i -n -p -C -r -w "$@"; }
for _ in $(seq 1 100); do inside /bin/systemctl is-active -q rapid 2>/dev/null && break; sleep 0.2; done

# 4. The checks.
failures=0
check() {  # check NAME COMMAND...: ok when COMMAND (inside) exits 0; the first failure ends it
  local name=$1; shift
  if out=$(inside /bin/sh -c "main_pid() { P=\$(systemctl show -p MainPID --value rapid); [ \"\$P\" -gt 0 ]; }
                               $*" 2>&1); then
    echo "ok: $name${out:+ ($out)}"
  else
    echo "FAIL: $name: $out"; failures=$((failures + 1))
    inside /bin/systemctl status rapid --no-pager 2>&1 | head -20 || true
    inside /bin/systemctl poweroff 2>/dev/null || true
    sleep 2
    exit 1
  fi
}
B=http://127.0.0.1:8080
# Type=exec: active once the binary runs, before it listens; /healthz says when it does.
check "rapid.service active, /healthz ok" 'systemctl is-active rapid &&
  for i in $(seq 1 100); do curl -sf -m 20 '$B'/healthz && break; sleep 0.1; done | grep "\"ok\""'
check "hardened (seccomp, no capabilities, no new privileges, LimitNOFILE)" \
  'main_pid && grep -q "^Seccomp:[[:space:]]*2" /proc/$P/status &&
   grep -q "^CapEff:[[:space:]]*0*$" /proc/$P/status && grep -q "^NoNewPrivs:[[:space:]]*1" /proc/$P/status &&
   grep "open files" /proc/$P/limits | tr -s " "'
check "a race plans with a certificate, simulates; the dashboard is served" \
  'r=$(curl -sf -m 20 -X POST '$B'/api/v1/races -d "{\"track\": \"hairpin\", \"agents\": [{\"id\": \"ego\", \"model\": \"dubins\"}, {\"id\": \"opp\", \"model\": \"dubins\", \"planner\": \"reactive\"}]}" |
       sed "s/.*\"race_id\":\"\([^\"]*\)\".*/\1/") && echo $r > /root/race_id &&
   curl -sf -m 20 -X POST '$B'/api/v1/races/$r/plan -d "{\"stamp\": 0, \"states\": {\"ego\": [2.5, 0.35, 1, 0], \"opp\": [1.3, -0.35, 1, 0]}, \"certify\": true}" | grep -q "\"certified\":true" &&
   curl -sf -m 20 -X POST '$B'/api/v1/races/$r/simulate -d "{\"action\": \"start\", \"realtime\": true}" >/dev/null && sleep 1 &&
   curl -sf -m 20 '$B'/api/v1/races/$r/simulation | grep -q "\"state\":\"running\"" &&
   curl -sf -m 20 -o /dev/null '$B'/ && echo $r'
check "kill -9: systemd starts it again, the race is back, it plans" \
  'r=$(cat /root/race_id); main_pid && kill -9 "$P" && sleep 0.5 &&
   for i in $(seq 1 100); do curl -sf -m 20 '$B'/healthz >/dev/null && break; sleep 0.1; done;
   [ "$(systemctl show -p NRestarts --value rapid)" = 1 ] && curl -sf -m 20 '$B'/api/v1/races/$r >/dev/null &&
   curl -sf -m 20 -X POST '$B'/api/v1/races/$r/plan -d "{\"stamp\": 1, \"states\": {\"ego\": [2.5, 0.35, 1, 0], \"opp\": [1.3, -0.35, 1, 0]}}" | grep -o "\"status\":\"[a-z_]*\""'
check "512 connections answered, the 8 beyond refused 503" \
  'python3 -c "
import socket, collections
codes, socks = collections.Counter(), []
for n in range(520):
    s = socket.create_connection((\"127.0.0.1\", 8080), timeout=10)
    s.sendall(b\"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n\")
    codes[s.recv(4096).split(b\" \", 2)[1].decode()] += 1
    socks.append(s)
print(dict(codes)); assert codes == {\"200\": 512, \"503\": 8}, codes
"'
check "systemctl stop: SIGTERM, exit 0" \
  'systemctl stop rapid && [ "$(systemctl show -p ExecMainStatus --value rapid)" = 0 ] &&
   [ "$(systemctl show -p Result --value rapid)" = success ] && systemctl start rapid'
check "a config error (listen off loopback, no token): exit 2, not restarted" \
  'cp /etc/rapid/rapid.json /root/rapid.json && sed -i "s/127.0.0.1:8080/0.0.0.0:8080/" /etc/rapid/rapid.json &&
   systemctl restart rapid; sleep 4; cp /root/rapid.json /etc/rapid/rapid.json;
   [ "$(systemctl show -p ExecMainStatus --value rapid)" = 2 ] && [ "$(systemctl show -p NRestarts --value rapid)" = 0 ] &&
   [ "$(systemctl show -p ActiveState --value rapid)" = failed ]'
inside /bin/systemctl poweroff 2>/dev/null || true
for _ in $(seq 1 50); do kill -0 "$init" 2>/dev/null || break; sleep 0.1; done
echo "systemd_check: $failures failure(s)"
[ "$failures" -eq 0 ]
