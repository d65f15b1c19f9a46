# Two commands on a fresh machine:  make demo   and   make test
.PHONY: setup demo test test-all bench build lint schema
PY := .venv/bin/python

# The Blender version matrix. `make test` runs the whole suite on Blender 4.5 LTS (.venv, the
# development Blender) and the tests marked `matrix` (every Blender-facing module, see
# pyproject.toml) on 4.2 LTS and 5.0, each in its own venv (.venv-4.2, .venv-5.0) that the
# set-up builds. `make test BPY=4.2` (or BPY="4.2 5.0") picks versions; `make test-all`
# runs the whole suite on every version.
BLENDERS := 4.2 4.5 5.0
MAIN_BPY := 4.5
BPY ?= $(BLENDERS)
# the subset for the other versions; MATRIX="" runs the whole suite there too
MATRIX ?= -m matrix

setup:
	bash tools/setup.sh

setup-bpy:
	bash tools/setup.sh $(BPY)

demo: setup
	$(PY) -m jewel_mirror demo --out out/demo

test: setup-bpy
	@failed=""; for v in $(BPY); do \
	  if [ "$$v" = "$(MAIN_BPY)" ]; then py=.venv/bin/python sel=""; \
	  else py=.venv-$$v/bin/python sel='$(MATRIX)'; fi; \
	  echo "== Blender $$v: $$py -m pytest -q $$sel"; \
	  start=$$(date +%s); \
	  $$py -m pytest -q $$sel || failed="$$failed $$v"; \
	  echo "== Blender $$v: $$(( $$(date +%s) - start )) s"; \
	done; \
	if [ -n "$$failed" ]; then echo "== failed on Blender$$failed"; exit 1; fi; \
	echo "== passed on Blender $(BPY)"

test-all:
	$(MAKE) test MATRIX=

bench: setup
	$(PY) benchmarks/bench_authoring.py

build: setup
	$(PY) tools/build_extension.py --out dist

lint: setup
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

schema: setup
	$(PY) -m jewel_mirror schema --out schemas/jewel.schema.json
