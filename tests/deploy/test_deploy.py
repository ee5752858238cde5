#!/usr/bin/python3
"""The deploy files checked on this machine, without Docker or Kubernetes.

  test_deploy.py compose BIN [REPO]   deploy/compose.yaml run natively
  test_deploy.py k8s BIN [REPO]       deploy/k8s/roomtrace.yaml against the daemon

compose: a native emulation of the compose topology, not a docker run. The file is read and
interpolated as `docker compose` would; its postgres service becomes a private cluster set up
as the postgres image's entrypoint does (initdb with POSTGRES_USER and POSTGRES_PASSWORD,
scram-sha-256 over TCP, POSTGRES_DB created by a socket-only temporary server, then the real
one); each daemon service runs the image's ENTRYPOINT (deploy/Dockerfile) with the service's
environment and configs, the image's paths mapped to BIN and temp folders, named volumes to
shared folders, service host names and container ports to 127.0.0.1 and free ports. The
healthchecks run as written (libpq's defaults are the container's socket and port). Then: both
daemons healthy, a job submitted to one is seen on the other, an artifact downloaded from the
other, every daemon stopped with its stop_signal within stop_grace_period.

k8s: the manifests' internal consistency (selectors and labels, named ports, the volume claim,
mounts against the daemon's arguments), every env var they set is one the daemon reads, and
the daemon started natively with the container's command, args, env and the config of the
secret the header comment creates: the probes answer on their ports, readiness fails and
liveness holds while the database is away.

Needs python3-yaml and PostgreSQL's server binaries (deploy/install-deps.sh); run as root, the
clusters run as `nobody` (PostgreSQL refuses root).
"""
import hashlib
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import yaml

failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)
    return ok


def finish():
    for f in cleanups[::-1]:
        try:
            f()
        except Exception as e:  # cleanup must not hide the result
            print(f"cleanup: {e}", file=sys.stderr)
    if failures:
        print(f"{len(failures)} check(s) failed", flush=True)
        sys.exit(1)
    print("all checks passed", flush=True)
    sys.exit(0)


cleanups = []


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def http(method, url, body=None, headers=None, timeout=30):
    req = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()
    except (urllib.error.URLError, ConnectionError, socket.timeout) as e:
        return 0, str(e).encode()


def wait_for(pred, seconds, step=0.1):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def daemon_env_names(repo):
    """The environment variables the daemon reads (server/ and the serve command)."""
    names = set()
    for d in ("server", "cli"):
        for f in os.listdir(os.path.join(repo, d)):
            if f.endswith(".cpp") and (d == "server" or f == "cmd_serve.cpp"):
                src = open(os.path.join(repo, d, f)).read()
                names |= set(re.findall(r'(?:getenv|env|num)\(\s*"([A-Z][A-Z0-9_]*)"', src))
    return names


def pg_bin(major):
    d = f"/usr/lib/postgresql/{major}/bin"
    return d if os.path.exists(os.path.join(d, "initdb")) else None


class Cluster:
    """A private PostgreSQL cluster in a temp folder (as nobody when root)."""

    def __init__(self, bindir, root):
        self.bin, self.root = bindir, root
        self.data, self.sock, self.port = os.path.join(root, "pgdata"), os.path.join(root, "pgsock"), free_port()
        self.as_ = ["runuser", "-u", "nobody", "--"] if os.geteuid() == 0 else []
        os.makedirs(self.sock, exist_ok=True)
        if os.geteuid() == 0:
            for p in (root, self.sock):
                shutil.chown(p, "nobody")

    def run(self, *argv, **kw):
        return subprocess.run(self.as_ + [os.path.join(self.bin, argv[0])] + list(argv[1:]), capture_output=True, text=True, **kw)

    def initdb(self, user, password):
        pw = os.path.join(self.root, "pwfile")
        with open(pw, "w") as f:
            f.write(password + "\n")
        if os.geteuid() == 0:
            shutil.chown(pw, "nobody")
        auth = ["--auth-local=trust", "--auth-host=scram-sha-256", f"--pwfile={pw}"] if password else ["--auth=trust"]
        r = self.run("initdb", "-D", self.data, "-U", user, "-E", "UTF8", "--no-sync", *auth)
        os.remove(pw)
        return r

    def start(self, listen):
        cleanups.append(lambda: self.run("pg_ctl", "-D", self.data, "-m", "immediate", "stop"))
        return self.run("pg_ctl", "-D", self.data, "-l", os.path.join(self.root, "pg.log"), "-w", "-o",
                        f"-p {self.port} -k {self.sock} -c listen_addresses='{listen}'", "start")

    def stop(self, mode="fast"):
        return self.run("pg_ctl", "-D", self.data, "-m", mode, "-w", "stop")

    def psql(self, user, db, sql):
        return self.run("psql", "-X", "-q", "-h", self.sock, "-p", str(self.port), "-U", user, "-d", db, "-v", "ON_ERROR_STOP=1", "-c", sql)


# ---------------------------------------------------------------- compose

VAR = re.compile(r"\$(?:(\$)|\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?[-?])([^}]*))?\}|([A-Za-z_][A-Za-z0-9_]*))")


class Unset(Exception):
    pass


def interpolate(v, env):
    """Compose's interpolation of every string value: $$, $V, ${V}, ${V:-d}, ${V-d}, ${V:?e}, ${V?e}."""
    if isinstance(v, dict):
        return {k: interpolate(x, env) for k, x in v.items()}
    if isinstance(v, list):
        return [interpolate(x, env) for x in v]
    if not isinstance(v, str):
        return v

    def sub(m):
        if m.group(1):
            return "$"
        name, op, arg = m.group(2) or m.group(5), m.group(3), m.group(4)
        val = env.get(name)
        empty = val is None or (op and op.startswith(":") and val == "")
        if op in (":?", "?") and empty:
            raise Unset(f"{name}: {arg}")
        if op in (":-", "-") and empty:
            return arg
        return val or ""

    return VAR.sub(sub, v)


def dockerfile(path):
    """The final stage of a Dockerfile: ENTRYPOINT, CMD (exec form), the files COPY'd from the
    build stage, WORKDIR, EXPOSE."""
    stage = {}
    for line in open(path).read().replace("\\\n", " ").splitlines():
        words = line.strip().split(None, 1)
        if not words or words[0].startswith("#"):
            continue
        op, rest = words[0].upper(), (words[1] if len(words) > 1 else "")
        if op == "FROM":
            stage = {"copies": [], "expose": [], "workdir": "/"}
        elif op in ("ENTRYPOINT", "CMD"):
            stage[op.lower()] = json.loads(rest)
        elif op == "COPY" and rest.startswith("--from="):
            stage["copies"].append(rest.split()[1:])
        elif op == "EXPOSE":
            stage["expose"] += [int(p.split("/")[0]) for p in rest.split()]
        elif op == "WORKDIR":
            stage["workdir"] = rest
    return stage


def env_dict(e):
    if isinstance(e, list):
        return dict(x.split("=", 1) for x in e)
    return {k: "" if v is None else str(v) for k, v in (e or {}).items()}


def compose(binary, repo):
    path = os.path.join(repo, "deploy", "compose.yaml")
    raw = yaml.safe_load(open(path))  # anchors and << merges resolved
    header = open(path).read()
    token = secrets.token_hex(16)
    token_sha = hashlib.sha256(token.encode()).hexdigest()
    # The header's own commands: the image tag it builds and the variables it sets.
    tag = re.search(r"docker build -f deploy/Dockerfile -t (\S+)", header)
    check(tag is not None, "compose.yaml: its header builds the image (docker build -f deploy/Dockerfile -t NAME)")
    image = tag.group(1) if tag else "roomtrace"
    # Every variable the file needs (no default) is one its header's command sets.
    body = "\n".join(l for l in header.splitlines() if not l.lstrip().startswith("#"))  # comments are not interpolated
    needed = {m.group(2) or m.group(5) for m in VAR.finditer(body) if not m.group(1) and m.group(3) not in (":-", "-")}
    for v in sorted(needed):
        check(re.search(rf"^#.*\b{v}=", header, re.M) is not None, f"compose.yaml: ${{{v}}} is set by the header's command")
    try:
        interpolate(raw, {})
        unset = None
    except Unset as e:
        unset = str(e)
    check(unset is not None and unset.startswith("ROOMTRACE_TOKEN_SHA256"), f"compose.yaml: `up` without ROOMTRACE_TOKEN_SHA256 stops ({unset})")
    spec = interpolate(raw, {"ROOMTRACE_TOKEN_SHA256": token_sha})
    services = spec["services"]
    df = dockerfile(os.path.join(repo, "deploy", "Dockerfile"))
    names = daemon_env_names(repo)
    pg_services = [n for n, s in services.items() if str(s.get("image", "")).split(":")[0] == "postgres"]
    daemons = [n for n, s in services.items() if s.get("image") == image]
    check(len(pg_services) == 1, f"compose.yaml: one postgres service ({pg_services})")
    check(len(daemons) >= 2, f"compose.yaml: at least two daemon services of image {image} ({daemons})")
    if failures:
        finish()
    tmp = tempfile.mkdtemp(prefix="roomtrace-compose-")
    cleanups.append(lambda: shutil.rmtree(tmp, ignore_errors=True))
    os.chmod(tmp, 0o755)
    volumes = {}  # named volume -> host folder (shared by every service that mounts it)
    for v in spec.get("volumes") or {}:
        volumes[v] = os.path.join(tmp, "volumes", v)
        os.makedirs(volumes[v])
    net = {}  # (service, container port) -> host port

    # -- postgres: as the image's docker-entrypoint.sh sets up a new PGDATA
    pgname = pg_services[0]
    pgs = services[pgname]
    major = str(pgs["image"]).split(":")[1].split(".")[0] if ":" in str(pgs["image"]) else "latest"
    bindir = pg_bin(major)
    if not check(bindir is not None, f"{pgname}: image {pgs['image']} has its server binaries here (/usr/lib/postgresql/{major}/bin, install-deps.sh)"):
        finish()
    penv = env_dict(pgs.get("environment"))
    user, password = penv.get("POSTGRES_USER", "postgres"), penv.get("POSTGRES_PASSWORD", "")
    db = penv.get("POSTGRES_DB", user)
    check(bool(password) or penv.get("POSTGRES_HOST_AUTH_METHOD") == "trust", f"{pgname}: POSTGRES_PASSWORD set (the image refuses to start without one)")
    mounts = {m.split(":")[1]: m.split(":")[0] for m in pgs.get("volumes", [])}
    check(mounts.get("/var/lib/postgresql/data") in volumes, f"{pgname}: a named volume on the image's PGDATA /var/lib/postgresql/data ({mounts})")
    pgroot = os.path.join(tmp, pgname)
    os.makedirs(pgroot)
    cl = Cluster(bindir, pgroot)
    if mounts.get("/var/lib/postgresql/data") in volumes:
        cl.data = os.path.join(volumes[mounts["/var/lib/postgresql/data"]], "pgdata")
        if os.geteuid() == 0:
            shutil.chown(volumes[mounts["/var/lib/postgresql/data"]], "nobody")
    r = cl.initdb(user, password)
    if not check(r.returncode == 0, f"{pgname}: initdb -U {user} (scram-sha-256 over TCP){'' if r.returncode == 0 else ': ' + r.stderr[-400:]}"):
        finish()
    net[(pgname, 5432)] = cl.port
    hc = pgs.get("healthcheck", {}).get("test", [])
    pg_health_env = dict(os.environ, PGHOST=cl.sock, PGPORT=str(cl.port))  # the container's libpq defaults

    def healthcheck(test, env):
        if not test or test[0] not in ("CMD", "CMD-SHELL"):
            return False
        argv = test[1:] if test[0] == "CMD" else ["sh", "-c", test[1]]
        if argv and argv[0] in ("pg_isready", "psql"):
            argv = [os.path.join(bindir, argv[0])] + argv[1:]
        return subprocess.run(argv, env=env, capture_output=True, timeout=30).returncode == 0

    # The image's first start: a temporary server on the socket only creates POSTGRES_DB; a
    # healthcheck that passes now lets the daemons start while TCP connections are refused.
    r = cl.start("")
    if not check(r.returncode == 0, f"{pgname}: the entrypoint's temporary server (socket only)"):
        finish()
    if db != "postgres":
        r = cl.psql(user, "postgres", f'CREATE DATABASE "{db}"')
        check(r.returncode == 0, f"{pgname}: CREATE DATABASE {db} {r.stderr.strip()}")
    check(not healthcheck(hc, pg_health_env),
          f"{pgname}: the healthcheck {hc[1:]} fails while the temporary init server accepts no TCP connections")
    cl.stop()
    r = cl.start("127.0.0.1")  # the image listens on *; here loopback
    if not check(r.returncode == 0, f"{pgname}: the server started"):
        finish()
    retries, interval = int(pgs.get("healthcheck", {}).get("retries", 3)), 0.2
    check(wait_for(lambda: healthcheck(hc, pg_health_env), retries * 2, interval), f"{pgname}: healthy ({hc[1:]})")

    # -- the daemons: the image's entrypoint, the service's environment, configs, volumes
    entry, cmd = df.get("entrypoint", []), df.get("cmd", [])
    binary_in_image = next((c[-1] for c in df["copies"] if c[-2].endswith("/bin/roomtrace")), None)
    check(binary_in_image is not None and entry[:1] == [binary_in_image], f"Dockerfile: the ENTRYPOINT runs the binary it copies ({entry[:1]} vs {binary_in_image})")
    procs, urls = {}, {}
    for name in daemons:
        s = services[name]
        dep = s.get("depends_on", {})
        check(isinstance(dep, dict) and dep.get(pgname, {}).get("condition") == "service_healthy",
              f"{name}: depends_on {pgname} with condition service_healthy")
        root = os.path.join(tmp, name)
        os.makedirs(root)
        paths = {binary_in_image: binary}
        for v in s.get("volumes", []):
            src, dst = v.split(":")[0], v.split(":")[1]
            check(src in volumes, f"{name}: volume {src} is a named volume of the file")
            paths[dst] = volumes.get(src, os.path.join(root, "anon"))
        for c in s.get("configs", []):
            c = {"source": c} if isinstance(c, str) else c
            top = spec.get("configs", {}).get(c["source"], {})
            target = c.get("target", "/" + c["source"])
            host = os.path.join(root, "configs", c["source"])
            os.makedirs(os.path.dirname(host), exist_ok=True)
            with open(host, "w") as f:
                f.write(top["content"] if "content" in top else open(os.path.join(os.path.dirname(path), top["file"])).read())
            paths[target] = host
        env = env_dict(s.get("environment"))
        for k in env:
            check(k in names, f"{name}: environment {k} is read by the daemon (server/config.cpp)")
        ports = [str(p).split(":") for p in s.get("ports", [])]
        cports = [int(p[-1]) for p in ports]
        check(all(p in df["expose"] for p in cports), f"{name}: its published ports {cports} are the image's EXPOSE {df['expose']}")
        own = {p: free_port() for p in cports}
        urls[name] = f"http://127.0.0.1:{own[cports[0]]}" if cports else None

        def native(arg):
            for p in sorted(paths, key=len, reverse=True):
                if arg == p or arg.startswith(p + "/"):
                    return paths[p] + arg[len(p):]
            for p, h in own.items():
                arg = re.sub(rf"^([0-9.:\[\]*a-z]*):{p}$", rf"\g<1>:{h}", arg)
            for (svc, p), h in net.items():
                arg = re.sub(rf"(?<![\w.-]){re.escape(svc)}:{p}(?!\d)", f"127.0.0.1:{h}", arg)
            return arg

        argv = [native(a) for a in (s.get("entrypoint") or entry) + (s.get("command") or cmd)]
        listen = next((argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--listen"), "")
        check(listen.rsplit(":", 1)[0] in ("0.0.0.0", "[::]", "::"),
              f"{name}: the daemon listens on every interface of its container ({listen}), where a published port arrives")
        denv = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": root}
        denv.update({k: native(v) for k, v in env.items()})
        log = open(os.path.join(root, "daemon.log"), "w")
        procs[name] = (subprocess.Popen(argv, env=denv, cwd=root, stdout=log, stderr=subprocess.STDOUT), s, own)
        cleanups.append(lambda p=procs[name][0]: p.poll() is None and p.kill())

    def daemon_health(name):
        p, s, own = procs[name]
        test = [re.sub(r":(\d+)(?=/|$)", lambda m: f":{own.get(int(m.group(1)), m.group(1))}", a) for a in s.get("healthcheck", {}).get("test", [])]
        return healthcheck(test, dict(os.environ))

    for name in daemons:
        ok = wait_for(lambda: procs[name][0].poll() is not None or daemon_health(name), 60, 0.2) and procs[name][0].poll() is None
        if not check(ok, f"{name}: healthy ({services[name].get('healthcheck', {}).get('test', [])[1:]})"):
            print(open(os.path.join(tmp, name, "daemon.log")).read()[-2000:])
            finish()
        check(http("GET", urls[name] + "/readyz")[0] == 200, f"{name}: GET /readyz 200")

    # -- one job across the two daemons
    a, b = urls[daemons[0]], urls[daemons[1]]
    auth = {"Authorization": f"Bearer {token}"}
    check(http("GET", a + "/v1/jobs")[0] == 401, f"{daemons[0]}: the config's tokens are in force (401 without one)")
    scene = os.path.join(tmp, "scene")
    r = subprocess.run([binary, "synth", "--preset", "office", "--seed", "31", "--step", "0.4", "--cell", "0.1", "-o", scene], capture_output=True)
    if not check(r.returncode == 0, "synth a small scene"):
        finish()
    st, body = http("POST", a + "/v1/uploads", open(os.path.join(scene, "scan_000.ply"), "rb").read(), dict(auth, **{"Content-Type": "application/octet-stream"}))
    if not check(st == 201, f"{daemons[0]}: upload 201 ({st} {body[:200]!r})"):
        finish()
    up = json.loads(body)["id"]
    origin = json.load(open(os.path.join(scene, "scans.json")))["scans"][0]["origin"]
    req = json.dumps({"scans": [{"upload": up, "origin": origin}]}).encode()
    st, body = http("POST", a + "/v1/jobs", req, dict(auth, **{"Content-Type": "application/json"}))
    if not check(st == 201, f"{daemons[0]}: job 201 ({st} {body[:200]!r})"):
        finish()
    job = json.loads(body)["id"]
    st, body = http("GET", f"{b}/v1/jobs/{job}", headers=auth)
    check(st == 200 and json.loads(body)["id"] == job, f"{daemons[1]}: sees the job submitted to {daemons[0]} ({st})")
    status = {}

    def done():
        st, body = http("GET", f"{b}/v1/jobs/{job}", headers=auth)
        if st == 200:
            status.update(json.loads(body))
        return status.get("status") in ("successful", "failed", "dismissed")

    wait_for(done, 120, 0.3)
    if not check(status.get("status") == "successful", f"{daemons[1]}: the job is successful ({status.get('status')} {status.get('error', '')})"):
        finish()
    arts = status["links"]["artifacts"]
    check(len(arts) > 0, f"{daemons[1]}: the job lists artifacts ({len(arts)})")
    for art in arts[:2]:
        href = art["href"] if art["href"].startswith("http") else b + art["href"]
        st, data = http("GET", href, headers=auth)
        check(st == 200 and hashlib.sha256(data).hexdigest() == art["sha256"] and len(data) == art["bytes"],
              f"{daemons[1]}: artifact {art['href'].rsplit('/', 1)[-1]} downloaded, {len(data)} bytes, its sha256")

    # -- shutdown: stop_signal, within stop_grace_period
    for name in daemons:
        p, s, _ = procs[name]
        sig = getattr(signal, s.get("stop_signal", "SIGTERM"))
        grace = float(re.match(r"(\d+)s?$", str(s.get("stop_grace_period", "10s"))).group(1))
        t0 = time.monotonic()
        p.send_signal(sig)
        try:
            rc = p.wait(grace)
        except subprocess.TimeoutExpired:
            rc = None
        check(rc == 0, f"{name}: exits 0 on {s.get('stop_signal', 'SIGTERM')} within stop_grace_period {grace:.0f} s ({rc}, {time.monotonic() - t0:.1f} s)")
    check(cl.stop().returncode == 0, f"{pgname}: stopped")
    finish()


# ---------------------------------------------------------------- k8s

def k8s(binary, repo):
    path = os.path.join(repo, "deploy", "k8s", "roomtrace.yaml")
    text = open(path).read()
    docs = [d for d in yaml.safe_load_all(text) if d]
    kinds = {}
    for d in docs:
        kinds.setdefault(d["kind"], []).append(d)
    for k in ("Deployment", "Service", "PersistentVolumeClaim"):
        check(len(kinds.get(k, [])) == 1, f"one {k}")
    if failures:
        finish()
    dep, svc, pvc = kinds["Deployment"][0], kinds["Service"][0], kinds["PersistentVolumeClaim"][0]
    pod = dep["spec"]["template"]
    labels = pod["metadata"].get("labels", {})
    sub = lambda sel: bool(sel) and all(labels.get(k) == v for k, v in sel.items())
    check(sub(dep["spec"]["selector"].get("matchLabels")), f"the Deployment's selector {dep['spec']['selector']} matches its pod labels {labels}")
    check(sub(svc["spec"].get("selector")), f"the Service's selector {svc['spec'].get('selector')} matches the pod labels {labels}")
    check("ReadWriteMany" in pvc["spec"].get("accessModes", []), f"the volume claim is ReadWriteMany ({pvc['spec'].get('accessModes')})")
    cs = pod["spec"]["containers"]
    check(len(cs) == 1, "one container")
    c = cs[0]
    cports = {p.get("name"): p["containerPort"] for p in c.get("ports", [])}
    resolve = lambda port: cports.get(port) if isinstance(port, str) else port
    for sp in svc["spec"]["ports"]:
        check(resolve(sp.get("targetPort", sp["port"])) in cports.values(), f"the Service's targetPort {sp.get('targetPort')} is a container port {cports}")
    img = c.get("image", "")
    check(":" in img.rsplit("/", 1)[-1] and not img.endswith(":latest") or c.get("imagePullPolicy") in ("IfNotPresent", "Never"),
          f"image {img}: a :latest or untagged image is pulled on every start unless imagePullPolicy says otherwise ({c.get('imagePullPolicy')})")
    argv = c.get("command", []) + c.get("args", [])
    df = dockerfile(os.path.join(repo, "deploy", "Dockerfile"))
    binary_in_image = next((x[-1] for x in df["copies"] if x[-2].endswith("/bin/roomtrace")), None)
    check(argv[:2] == [binary_in_image, "serve"] or (not c.get("command") and df.get("entrypoint", [])[:1] == [binary_in_image]),
          f"the container runs {binary_in_image} serve ({argv[:2]})")
    opt = lambda k: next((argv[i + 1] for i, a in enumerate(argv[:-1]) if a == k), None)
    listen = opt("--listen") or ""
    check(listen.rsplit(":", 1)[0] in ("0.0.0.0", "[::]", "::"), f"--listen {listen}: every interface of the pod")
    check(listen.rsplit(":", 1)[-1].isdigit() and int(listen.rsplit(":", 1)[-1]) in cports.values(), f"--listen {listen} is on a container port {cports}")
    vols = {v["name"]: v for v in pod["spec"].get("volumes", [])}
    mounts = {m["mountPath"]: m for m in c.get("volumeMounts", [])}
    data_mount = mounts.get(opt("--data"))
    check(data_mount is not None and vols.get(data_mount["name"], {}).get("persistentVolumeClaim", {}).get("claimName") == pvc["metadata"]["name"],
          f"--data {opt('--data')} is the mount of claim {pvc['metadata']['name']}")
    cfg = opt("--config") or ""
    cfg_mount = mounts.get(os.path.dirname(cfg))
    secret_items = {}
    if check(cfg_mount is not None and "secret" in vols.get(cfg_mount["name"], {}), f"--config {cfg} is in a mounted secret"):
        sv = vols[cfg_mount["name"]]["secret"]
        secret_items = {i["path"]: i["key"] for i in sv.get("items", [])}
        check(os.path.basename(cfg) in secret_items, f"the secret's items put {os.path.basename(cfg)} there ({secret_items})")
    # The secret as the header's kubectl command creates it.
    cmd, inside = "", False
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        body = line.lstrip("#").strip()
        inside = inside or body.startswith("kubectl create secret generic")
        if inside:
            cmd += " " + body.rstrip("\\")
            if not body.endswith("\\"):
                break
    literals = {k: v.strip("'") for k, v in re.findall(r"--from-literal=([^=\s]+)=('[^']*'|\S+)", cmd)}
    if check(bool(literals), f"the header creates the secret ({cmd.strip()[:60]}...)"):
        secret_name = cmd.split()[4]
        refs = [e["valueFrom"]["secretKeyRef"] for e in c.get("env", []) if "valueFrom" in e and "secretKeyRef" in e["valueFrom"]]
        if cfg_mount is not None and "secret" in vols.get(cfg_mount["name"], {}):
            refs.append({"name": vols[cfg_mount["name"]]["secret"]["secretName"], "key": secret_items.get(os.path.basename(cfg))})
        for r in refs:
            check(r["name"] == secret_name and r["key"] in literals, f"secret {r['name']} key {r['key']} is one the header creates ({secret_name}: {sorted(literals)})")
    names = daemon_env_names(repo)
    for e in c.get("env", []):
        check(e["name"] in names, f"env {e['name']} is read by the daemon")
    for probe in ("readinessProbe", "livenessProbe"):
        g = c.get(probe, {}).get("httpGet", {})
        check(resolve(g.get("port")) in cports.values(), f"{probe} port {g.get('port')} is a container port")
    if failures:
        finish()

    # -- the daemon natively: the container's argv, env, the secret's config
    tmp = tempfile.mkdtemp(prefix="roomtrace-k8s-")
    cleanups.append(lambda: shutil.rmtree(tmp, ignore_errors=True))
    os.chmod(tmp, 0o755)
    bindir = pg_bin(15) or next((pg_bin(v) for v in range(20, 12, -1) if pg_bin(v)), None)
    if not check(bindir is not None, "PostgreSQL server binaries"):
        finish()
    os.makedirs(os.path.join(tmp, "pg"))
    cl = Cluster(bindir, os.path.join(tmp, "pg"))
    check(cl.initdb("roomtrace", "").returncode == 0, "initdb")
    check(cl.start("127.0.0.1").returncode == 0, "the cluster started")
    cl.psql("roomtrace", "postgres", "CREATE DATABASE roomtrace")
    token = secrets.token_hex(16)
    conf = literals.get(secret_items.get(os.path.basename(cfg), ""), "")
    conf = re.sub(r"<sha256[^>]*>", hashlib.sha256(token.encode()).hexdigest(), conf)  # the placeholder the operator fills in
    cfg_dir = os.path.join(tmp, "etc")
    os.makedirs(cfg_dir)
    with open(os.path.join(cfg_dir, os.path.basename(cfg)), "w") as f:
        f.write(conf)
    port = free_port()
    paths = {binary_in_image: binary, opt("--data"): os.path.join(tmp, "data"), os.path.dirname(cfg): cfg_dir}
    os.makedirs(paths[opt("--data")])

    def native(a):
        for p in sorted(paths, key=len, reverse=True):
            if a == p or a.startswith(p + "/"):
                return paths[p] + a[len(p):]
        return re.sub(rf":{re.escape(listen.rsplit(':', 1)[-1])}$", f":{port}", a) if a == listen else a

    full = argv if c.get("command") else df["entrypoint"] + argv
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": tmp}
    store = f"postgresql://roomtrace@127.0.0.1:{cl.port}/roomtrace"  # the secret's store, on this machine's cluster
    for e in c.get("env", []):
        if "value" in e:
            env[e["name"]] = e["value"]
        elif e.get("valueFrom", {}).get("secretKeyRef", {}).get("key") == "store":
            env[e["name"]] = store
    log = open(os.path.join(tmp, "daemon.log"), "w")
    p = subprocess.Popen([native(a) for a in full], env=env, cwd=tmp, stdout=log, stderr=subprocess.STDOUT)
    cleanups.append(lambda: p.poll() is None and p.kill())
    url = f"http://127.0.0.1:{port}"
    rp, lp = c["readinessProbe"]["httpGet"]["path"], c["livenessProbe"]["httpGet"]["path"]
    up = wait_for(lambda: p.poll() is not None or http("GET", url + rp, timeout=2)[0] == 200, 30, 0.2) and p.poll() is None
    if not check(up, f"the daemon starts with the container's command, env and the secret's config.json; readiness {rp} 200"):
        print(open(os.path.join(tmp, "daemon.log")).read()[-2000:])
        finish()
    check(http("GET", url + lp)[0] == 200, f"liveness {lp} 200")
    check(http("GET", url + "/v1/jobs")[0] == 401, "the secret's tokens are in force (401 without one)")
    check(http("GET", url + "/v1/jobs", headers={"Authorization": f"Bearer {token}"})[0] == 200, "a token of the secret is accepted")
    check(cl.stop().returncode == 0, "the database stopped")
    check(wait_for(lambda: http("GET", url + rp, timeout=5)[0] == 503, 10), f"readiness {rp} 503 while the database is away (the pod leaves the Service)")
    check(http("GET", url + lp, timeout=5)[0] == 200, f"liveness {lp} still 200 (a database outage restarts no pod)")
    grace = dep["spec"]["template"]["spec"].get("terminationGracePeriodSeconds", 30)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        rc = p.wait(grace)
    except subprocess.TimeoutExpired:
        rc = None
    check(rc == 0, f"exits 0 on SIGTERM within terminationGracePeriodSeconds {grace} ({rc}, {time.monotonic() - t0:.1f} s)")
    finish()


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("compose", "k8s"):
        sys.exit(__doc__)
    binary = os.path.realpath(sys.argv[2])
    repo = os.path.realpath(sys.argv[3] if len(sys.argv) > 3 else os.path.join(os.path.dirname(__file__), "..", ".."))
    (compose if sys.argv[1] == "compose" else k8s)(binary, repo)
