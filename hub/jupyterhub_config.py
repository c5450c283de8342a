# JupyterHub's settings for serving the course to a class from one machine (`make hub`; README,
# "A class on JupyterHub"). The hub runs as root from the venv that `make hub` builds in its
# prefix (HUB_PREFIX, default /opt/handson-sea) and starts each student's server as that student.
#
# Who logs in: the members of two Unix groups, the students (HANDSON_HUB_STUDENTS, default
# handson-students) and the instructors (HANDSON_HUB_INSTRUCTORS, default handson-instructors,
# who are also the hub's admins). How they log in (HANDSON_HUB_AUTH):
#   pam     (default) their Unix password: a real class on the university's machine;
#   shared  one password for all (HANDSON_HUB_PASSWORD, 8 characters or more): a lab's own
#           machine; the names that can log in are still the groups' members.
# For the university's single sign-on, set c.JupyterHub.authenticator_class to OAuthenticator's
# (pip install oauthenticator) in a file of your own that loads this one (load_subconfig).
#
# Where it listens: HANDSON_HUB_IP (default 127.0.0.1: this machine only; 0.0.0.0 behind TLS
# for a class), HANDSON_HUB_PORT (8000), HANDSON_HUB_API_PORT (the hub's own, 8081) and
# HANDSON_HUB_PROXY_API_PORT (8001). Its database and cookie secret: HANDSON_HUB_STATE (default
# HUB_PREFIX/state, root's only). The nbgrader exchange: HANDSON_HUB_EXCHANGE (default
# HUB_PREFIX/exchange).
import grp
import io
import os
import pwd
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from jupyterhub.spawner import LocalProcessSpawner

c = get_config()  # noqa: F821 (JupyterHub's config loader defines it)

REPO = Path(__file__).resolve().parents[1]      # the checkout: solutions, read by root only
VENV = Path(sys.prefix)                          # HUB_PREFIX/venv, from which the hub runs
PREFIX = VENV.parent
STATE = Path(os.environ.get("HANDSON_HUB_STATE", PREFIX / "state"))
EXCHANGE = Path(os.environ.get("HANDSON_HUB_EXCHANGE", PREFIX / "exchange"))
STUDENTS = os.environ.get("HANDSON_HUB_STUDENTS", "handson-students")
INSTRUCTORS = os.environ.get("HANDSON_HUB_INSTRUCTORS", "handson-instructors")
#: The folders a student's home gets (the student edition and its data, which the notebooks
#: read as ../data/) and an instructor's nbgrader course.
COURSE_HOME = "handson-sea"
NBGRADER_HOME = "handson-sea-course"

# Per student: what the spawner can enforce. SystemdSpawner (where systemd runs the machine)
# caps the whole server, kernels included, at mem_limit and cpu_limit cores. Elsewhere
# (LocalProcessSpawner: a container, a machine without systemd) nothing caps a user's total or
# their CPU share; CourseSpawner below caps each process's data at mem_limit and the number of
# processes of each student. The figures are the course's sizing (hub/sizing.py).
sys.path.insert(0, str(Path(__file__).resolve().parent))
from sizing import PER_STUDENT  # noqa: E402

c.Spawner.mem_limit = os.environ.get("HANDSON_HUB_MEM_LIMIT", PER_STUDENT["memory_limit"])
c.Spawner.cpu_limit = float(os.environ.get("HANDSON_HUB_CPU_LIMIT", PER_STUDENT["cpu_limit"]))
#: A student's processes at most (servers, kernels, their threads count on Linux): a fork bomb
#: stops there.
MAX_PROCESSES = 512

c.JupyterHub.ip = os.environ.get("HANDSON_HUB_IP", "127.0.0.1")
c.JupyterHub.port = int(os.environ.get("HANDSON_HUB_PORT", "8000"))
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = int(os.environ.get("HANDSON_HUB_API_PORT", "8081"))
c.ConfigurableHTTPProxy.api_url = (
    f"http://127.0.0.1:{int(os.environ.get('HANDSON_HUB_PROXY_API_PORT', '8001'))}")
c.ConfigurableHTTPProxy.command = [str(PREFIX / "proxy" / "node_modules" / ".bin" /
                                       "configurable-http-proxy")]
STATE.mkdir(mode=0o700, parents=True, exist_ok=True)
c.JupyterHub.db_url = f"sqlite:///{STATE / 'jupyterhub.sqlite'}"
c.JupyterHub.cookie_secret_file = str(STATE / "jupyterhub_cookie_secret")
c.ConfigurableHTTPProxy.pid_file = str(STATE / "jupyterhub-proxy.pid")


def members(group: str) -> set[str]:
    """The user names in Unix group ``group`` (primary members too); none if it is missing."""
    try:
        g = grp.getgrnam(group)
    except KeyError:
        return set()
    return set(g.gr_mem) | {p.pw_name for p in pwd.getpwall() if p.pw_gid == g.gr_gid}


auth = os.environ.get("HANDSON_HUB_AUTH", "pam")
if auth == "pam":
    c.JupyterHub.authenticator_class = "pam"
    c.PAMAuthenticator.allowed_groups = {STUDENTS, INSTRUCTORS}
    c.PAMAuthenticator.admin_groups = {INSTRUCTORS}
elif auth == "shared":
    c.JupyterHub.authenticator_class = "shared-password"
    c.SharedPasswordAuthenticator.user_password = os.environ["HANDSON_HUB_PASSWORD"]
    # read when the hub starts: restart it after adding a student to the group
    c.Authenticator.allowed_users = members(STUDENTS) | members(INSTRUCTORS)
    if os.environ.get("HANDSON_HUB_ADMIN_PASSWORD"):  # 32 characters or more
        c.SharedPasswordAuthenticator.admin_password = os.environ["HANDSON_HUB_ADMIN_PASSWORD"]
        c.Authenticator.admin_users = members(INSTRUCTORS)
else:
    sys.exit(f"HANDSON_HUB_AUTH={auth!r}: say pam or shared")

# --- each user's server ------------------------------------------------------------------------
c.Spawner.cmd = [str(VENV / "bin" / "jupyterhub-singleuser")]
c.Spawner.default_url = "/lab"
# a server imports JupyterLab and nbgrader before it answers: on a busy machine (a class logging
# in at once) that takes longer than JupyterHub's 30 s
c.Spawner.http_timeout = 120
c.Spawner.start_timeout = 120
c.Spawner.environment = {
    # the venv's bin first: nbgrader's generate_assignment and the kernels run from it
    "PATH": f"{VENV / 'bin'}:/usr/local/bin:/usr/bin:/bin",
    "MPLBACKEND": "module://matplotlib_inline.backend_inline",
    "OPENBLAS_NUM_THREADS": "1",
    "HANDSON_NBGRADER_EXCHANGE": str(EXCHANGE),
}
# nbgrader's exchange: instructors release into it and collect from it, students fetch and
# submit; its root is writable by all, sticky like /tmp (nbgrader keeps each file's owner).
EXCHANGE.mkdir(parents=True, exist_ok=True)
EXCHANGE.chmod(0o1777)

c.JupyterHub.services = [{
    "name": "idle-culler",
    "command": [str(VENV / "bin" / "python"), "-m", "jupyterhub_idle_culler",
                "--timeout=3600", "--cull-every=300"],
}]
c.JupyterHub.load_roles = [{
    "name": "idle-culler",
    "scopes": ["list:users", "read:users:activity", "read:servers", "delete:servers"],
    "services": ["idle-culler"],
}]


def give(user: str, tree: Path, into: str) -> None:
    """Copy ``tree`` into ``~user/into`` as ``user`` (so that a link in the home cannot make
    root write elsewhere), keeping every file already there: a student's work is never
    replaced. The home becomes the user's only: classmates cannot read each other's work."""
    pw = pwd.getpwnam(user)
    data = io.BytesIO()

    def anonymous(member: tarfile.TarInfo) -> tarfile.TarInfo:
        member.uid = member.gid = 0
        member.uname = member.gname = ""
        member.mode |= 0o600
        return member

    with tarfile.open(fileobj=data, mode="w") as tar:
        tar.add(tree, arcname=into, filter=anonymous)
    subprocess.run(["sh", "-c", "chmod go-rwx . && exec tar -x --skip-old-files --no-same-owner"],
                   input=data.getvalue(), user=pw.pw_uid, group=pw.pw_gid, extra_groups=[],
                   cwd=pw.pw_dir, env={"PATH": "/usr/bin:/bin"}, check=True,
                   capture_output=True, umask=0o077)


def pre_spawn(spawner) -> None:
    """The course into the user's home: the student edition for everyone, the nbgrader course
    (made from the solutions) for an instructor; Jupyter's settings by role."""
    name = spawner.user.name
    if pwd.getpwnam(name).pw_uid == 0:
        raise RuntimeError("no server runs as root")
    instructor = name in members(INSTRUCTORS)
    if not instructor and name not in members(STUDENTS):
        raise RuntimeError(f"{name} is in neither {STUDENTS} nor {INSTRUCTORS}")
    give(name, PREFIX / "course", COURSE_HOME)
    # the virtual robot's engine, compiled by make hub: numba's cache of a read-only installation
    # is the user's ~/.cache/handson_lab (handson_lab.robot.kernel.cache_folder); without it each
    # student's first kernel compiles it (10 s and more)
    if (PREFIX / "numba-cache").is_dir():
        give(name, PREFIX / "numba-cache", ".cache/handson_lab")
    config = [str(PREFIX / "config" / "common")]
    if instructor:
        from handson_lab.student import write_nbgrader_course

        with tempfile.TemporaryDirectory() as tmp:
            course = Path(tmp) / "course"
            write_nbgrader_course(sorted((REPO / "notebooks").glob("[0-9]*.ipynb")), course,
                                  REPO / "data")
            give(name, course, NBGRADER_HOME)
        spawner.environment["HANDSON_NBGRADER_COURSE"] = str(
            Path(pwd.getpwnam(name).pw_dir) / NBGRADER_HOME)
    else:  # Assignments only: no Formgrader, no "Create assignment", no course list
        config.insert(0, str(PREFIX / "config" / "student"))
    spawner.environment["JUPYTER_CONFIG_PATH"] = os.pathsep.join(config)


c.Spawner.pre_spawn_hook = pre_spawn


class CourseSpawner(LocalProcessSpawner):
    """LocalProcessSpawner with limits on each process: its data (heap and private mappings,
    ``RLIMIT_DATA``) at ``mem_limit``, so a kernel that asks for more gets a ``MemoryError``,
    and the student's processes at ``MAX_PROCESSES``. It cannot cap a student's total memory
    or CPU share: SystemdSpawner can. (Not the address space: a kernel maps about 2.5 times
    what it holds, 1.4 GiB for 0.36 GiB resident after Module 1.)"""

    def make_preexec_fn(self, name):
        become = super().make_preexec_fn(name)
        memory = int(self.mem_limit) if self.mem_limit else resource.RLIM_INFINITY

        def preexec():
            resource.setrlimit(resource.RLIMIT_DATA, (memory, memory))
            resource.setrlimit(resource.RLIMIT_NPROC, (MAX_PROCESSES, MAX_PROCESSES))
            become()

        return preexec


if Path("/run/systemd/system").is_dir() and shutil.which("systemd-run"):
    c.JupyterHub.spawner_class = "systemd"
    c.SystemdSpawner.isolate_tmp = True
    c.SystemdSpawner.disable_user_sudo = True
else:
    c.JupyterHub.spawner_class = CourseSpawner
