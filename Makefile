# The two commands of the README: `make run` and `make test`. Both set up .venv/ first.
PY := .venv/bin/python
IMAGE ?= data/examples/wrinkled_cloth.jpg

.PHONY: setup run test bench clean

setup:
	@bash scripts/setup.sh

run: setup
	$(PY) -m flatten.perceive $(IMAGE) out=overlay.png

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

bench: setup
	$(PY) -m flatten.bench perception

clean:
	rm -rf .venv build *.egg-info
