# Two commands do all the set-up on a fresh machine with Python 3.11+:
#   make lab    open the course in JupyterLab (creates .venv and installs the pack on first use)
#   make test   run every test: unit tests, then every notebook under nbval
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := lock/requirements.txt
LOCK_EXTRAS := --extra test --extra lab --extra browser --extra hub
export MPLBACKEND := Agg

.PHONY: hub hub-install lab test unit notebooks html key bench clean test-min test-latest clean-notebooks test-browser

# Every package comes from the lock (exact versions and hashes, for every platform): a student who
# installs next month gets what CI tested. `make lock` re-resolves it; `make test-latest` tries
# the newest versions pyproject.toml allows.
$(STAMP): pyproject.toml $(LOCK)
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
	  { echo "Python 3.11 or newer is needed (found: $$($(PYTHON) --version))"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	$(BIN)/python -c 'import handson_lab.robot.engine'   # compiles the virtual robot, once
	@$(MAKE) --no-print-directory git-filter
	touch $(STAMP)

# Re-resolves the lock from pyproject.toml's ranges (after changing a dependency, or to move the
# course to newer versions: then run make test, and commit the lock with what it changed).
# uv (the version the lock pins) runs from a venv of its own, so a pyproject.toml that the lock
# does not satisfy yet can still be locked.
.PHONY: lock
lock:
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install --quiet "$$(grep -o '^uv==[^ ]*' $(LOCK))"
	.venv-lock/bin/uv pip compile pyproject.toml lock/tools.in $(LOCK_EXTRAS) --universal \
	  --python-version 3.11 --fork-strategy fewest --generate-hashes --quiet \
	  --custom-compile-command 'make lock' -o $(LOCK)

# Cell ids stay; of language_info only the name stays (JupyterLab adds the kernel's version).
STRIP := '$(abspath $(BIN))/python' -m nbstripout --keep-id --extra-keys \
  'metadata.language_info.codemirror_mode metadata.language_info.file_extension \
  metadata.language_info.mimetype metadata.language_info.nbconvert_exporter \
  metadata.language_info.pygments_lexer metadata.language_info.version'

# Outputs that JupyterLab saves into a notebook stay on disk but never reach git: the clean filter
# named in .gitattributes strips them (cell ids kept) whenever git reads a notebook.
.PHONY: git-filter
git-filter:
	@if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then \
	  git config filter.nbstripout.clean "$(STRIP)" && \
	  git config filter.nbstripout.smudge cat && \
	  git config diff.ipynb.textconv "$(STRIP) -t" && \
	  echo "git: notebooks are stripped of outputs on commit (filter nbstripout)"; fi

# Removes outputs and execution counts from the notebooks on disk (git already ignores them).
clean-notebooks: $(STAMP)
	$(STRIP) notebooks/*.ipynb

# tools/lab.py: the course's jupyter-config/ (no news pop-up), --no-browser where no display is,
# the URL with its token printed on its own line, --allow-root as root.
lab: $(STAMP)
	$(BIN)/python tools/lab.py notebooks

test: unit notebooks

unit: $(STAMP)
	$(BIN)/python -m pytest -n 2 tests

# Notebooks run headless (HANDSON_LAB_HEADLESS=1: sliders render their default state once),
# two notebooks at a time (--dist loadfile keeps each notebook in one kernel).
notebooks: $(STAMP)
	HANDSON_LAB_HEADLESS=1 $(BIN)/python -m pytest --nbval-lax -n 2 --dist loadfile \
	  -p no:cacheprovider notebooks

html: $(STAMP)
	mkdir -p html
	HANDSON_LAB_HEADLESS=1 $(BIN)/jupyter nbconvert --to html --execute --output-dir html \
	  notebooks/*.ipynb

key: $(STAMP)
	HANDSON_LAB_HEADLESS=1 $(BIN)/handson-lab key --out answer-key

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# JupyterLab in headless Chromium (Debian's chromium; .ci/run installs it), every notebook as a
# student uses it: tests_browser/, screenshots and reports in build/browser/.
test-browser: $(STAMP)
	$(BIN)/python -m pytest -p no:cacheprovider tests_browser

# The suite on the lowest supported versions of the runtime dependencies (constraints-min.txt).
test-min:
	$(PYTHON) -m venv .venv-min
	.venv-min/bin/python -m pip install --quiet -c constraints-min.txt -e '.[test]'
	.venv-min/bin/python -m pytest -n 2 tests
	HANDSON_LAB_HEADLESS=1 .venv-min/bin/python -m pytest --nbval-lax -n 2 --dist loadfile \
	  -p no:cacheprovider notebooks

# The suite on the newest versions that pyproject.toml allows, outside the lock: what a drift of
# the dependencies would break (.ci/drift records it on every CI run). The class on the hub
# (tests/test_hub.py) is left out: its hub installs the lock whatever runs the tests.
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade -e '.[test,lab,browser,hub]'
	.venv-latest/bin/python -m pip freeze --exclude-editable > .venv-latest/versions.txt
	.venv-latest/bin/python -m pytest -n 2 -p no:cacheprovider tests \
	  --deselect tests/test_hub.py::test_a_class_on_the_hub
	HANDSON_LAB_HEADLESS=1 .venv-latest/bin/python -m pytest --nbval-lax -n 2 --dist loadfile \
	  -p no:cacheprovider notebooks

# make hub: the course served to a class from this machine (README, "A class on JupyterHub").
# Everything the students' servers run lives in HUB_PREFIX, readable by every user: a venv made
# from a system Python (a Python under /root or a home is unreadable to the students), the pack
# and JupyterHub from the lock (installed by the lock's uv, which links from its cache), the proxy
# from hub/package-lock.json, the student edition and its data, the students' and instructors'
# Jupyter settings. The pack is built from a copy of its sources, so nothing (build/, *.egg-info)
# is written into this checkout, which is then closed to everyone but its owner: it holds the
# solutions. Python's bytecode is compiled at install (--compile-bytecode): the students cannot
# write it into the prefix, and without it every server, kernel and nbgrader command of theirs
# compiles each module it imports, every time (minutes for a kernel on a busy machine). The
# virtual robot's engine is compiled once too (the installed one: -P keeps the checkout's off
# sys.path), into HUB_PREFIX/numba-cache, which the hub copies into each home's numba cache. HANDSON_HUB_* variables say where the hub listens
# (hub/jupyterhub_config.py).
HUB_PREFIX ?= /opt/handson-sea
HUB_PYTHON ?= /usr/bin/python3
HUB_STAMP  := $(HUB_PREFIX)/.installed
HUB_BIN    := $(HUB_PREFIX)/venv/bin

hub: $(HUB_STAMP)
	$(HUB_BIN)/jupyterhub -f '$(abspath hub/jupyterhub_config.py)'

hub-install: $(HUB_STAMP)

$(HUB_STAMP): $(STAMP) hub/package-lock.json $(wildcard hub/*.py hub/jupyter-config/*/* hub/jupyter-config/*/*/*)
	@test "$$(id -u)" = 0 || { echo "make hub: run as root (the hub starts each student's server as that student)"; exit 1; }
	@case '$(abspath $(HUB_PREFIX))/' in '$(CURDIR)'/*) echo "make hub: HUB_PREFIX inside the checkout, which make hub closes"; exit 1;; esac
	@$(HUB_PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
	  { echo "make hub: HUB_PYTHON=$(HUB_PYTHON) is not Python 3.11 or newer"; exit 1; }
	@command -v npm >/dev/null || { echo "make hub: npm is missing: apt-get install -y nodejs npm"; \
	  export DEBIAN_FRONTEND=noninteractive; apt-get update && apt-get install -y nodejs npm; }
	umask 022 && mkdir -p $(HUB_PREFIX) && rm -rf $(HUB_PREFIX)/venv && \
	  $(HUB_PYTHON) -m venv --without-pip $(HUB_PREFIX)/venv && \
	  $(BIN)/uv pip install --quiet --python $(HUB_BIN)/python --require-hashes --no-deps --compile-bytecode -r $(LOCK) && \
	  src=$$(mktemp -d) && cp -r pyproject.toml README.md handson_lab $$src/ && \
	  $(BIN)/uv pip install --quiet --python $(HUB_BIN)/python --no-deps --no-build-isolation --no-cache --compile-bytecode $$src && \
	  rm -rf $$src && $(BIN)/uv pip check --quiet --python $(HUB_BIN)/python && \
	  rm -rf $(HUB_PREFIX)/numba-cache && \
	  NUMBA_CACHE_DIR=$(HUB_PREFIX)/numba-cache $(HUB_BIN)/python -P -c 'import handson_lab.robot.engine'
	umask 022 && mkdir -p $(HUB_PREFIX)/proxy && cp hub/package.json hub/package-lock.json $(HUB_PREFIX)/proxy/ && \
	  npm ci --prefix $(HUB_PREFIX)/proxy --omit=dev --no-audit --no-fund --loglevel=error
	umask 022 && rm -rf $(HUB_PREFIX)/course $(HUB_PREFIX)/config && \
	  $(HUB_BIN)/handson-lab student notebooks/[0-9]*.ipynb --out $(HUB_PREFIX)/course/notebooks && \
	  cp -r data $(HUB_PREFIX)/course/data && cp -r hub/jupyter-config $(HUB_PREFIX)/config && \
	  mkdir -p $(HUB_PREFIX)/config/common/labconfig && cp jupyter-config/labconfig/default_setting_overrides.json $(HUB_PREFIX)/config/common/labconfig/
	chmod -R a+rX,go-w $(HUB_PREFIX)
	chmod go-rwx .
	touch $(HUB_STAMP)

clean:
	rm -rf $(VENV) .venv-min .venv-latest .venv-lock html answer-key
