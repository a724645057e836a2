#!/usr/bin/env python3
"""Mutation fuzzing of model loading through MuJoCo itself: each mutated MJCF or URDF file is
given to `smal inspect` in a subprocess (an engine abort or a crash would end an in-process
harness), for SECONDS; a run that ends by a signal, prints a panic or fails without an
`error:` line is kept in OUT_DIR as a finding.

Usage: scripts/fuzz_load.py SMAL_BINARY SECONDS OUT_DIR   (e.g. target/release/smal 600 fuzz)"""
import os, random, subprocess, sys, time, shutil
smal, seconds, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
seeds = [("xml", open(f"{root}/models/ant.xml", "rb").read()),
         ("xml", open(f"{root}/models/ring_ant_10.xml", "rb").read()),
         ("xml", open(f"{root}/tests/data/boom.xml", "rb").read())]
seeds.append(("urdf", b'<robot name="r"><link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link><link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><cylinder radius="0.02" length="0.3"/></geometry></collision></link><joint name="j" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/></joint></robot>'))
tokens = [b"nan", b"inf", b"-inf", b"-1", b"0", b"1e308", b"-1e308", b"99999999999999999999", b'"', b"'",
          b"<", b">", b"/>", b"</", b"=", b" ", b"\n", b"\0", b"\xff\xfe", b"1e-300", b"0 0 0 0 0 0 0",
          b'<include file="x.xml"/>', b'type="hinge"', b'type="free"', b'type="mesh"', b'limited="true"',
          b"<body>", b"</body>", b"<joint/>", b"<geom/>", b'<freejoint/>', b'type="revolute"', b'type="floating"']
rng = random.Random(12345)
def mutate(b):
    v = bytearray(b)
    for _ in range(rng.randint(1, 4)):
        n = len(v); at = rng.randint(0, n) if n else 0
        k = rng.randint(0, 4)
        if k == 0 and n: v[min(at, n - 1)] = rng.randint(0, 255)
        elif k == 1: v[at:at] = rng.choice(tokens)
        elif k == 2 and n: del v[at:at + rng.randint(1, 16)]
        elif k == 3 and n:
            a = rng.randint(0, n - 1); v[at:at] = v[a:a + rng.randint(1, 64)]
        else:
            # replace a number-looking token
            v[at:at + rng.randint(1, 4)] = rng.choice(tokens)
    return bytes(v)
os.makedirs(out, exist_ok=True)
work = os.path.join(out, "work"); os.makedirs(work, exist_ok=True)
start = time.time(); tried = ok = refused = 0; findings = []
while time.time() - start < seconds:
    kind, seed = rng.choice(seeds)
    data = mutate(seed)
    path = os.path.join(work, f"m.{kind}")
    open(path, "wb").write(data)
    r = subprocess.run([smal, "inspect", path], capture_output=True, timeout=60)
    tried += 1
    err = r.stderr.decode("utf-8", "replace")
    if r.returncode < 0 or "panicked" in err or (r.returncode != 0 and not err.startswith(("error:", "smal: warning"))):
        k = len(findings)
        shutil.copy(path, os.path.join(out, f"finding_{k}.{kind}"))
        findings.append((r.returncode, err[:300]))
    elif r.returncode == 0: ok += 1
    else: refused += 1
print(f"load fuzz: {tried} inputs in {time.time()-start:.0f} s: {ok} loaded, {refused} refused with an error, {len(findings)} findings")
for k, (rc, e) in enumerate(findings[:20]):
    print(f"finding {k}: rc {rc}: {e!r}")
