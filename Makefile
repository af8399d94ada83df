# One command each: `make demo` (set up, then run the main job), `make test`.
.PHONY: setup demo test test-slow regression bench
setup:
	bash scripts/setup.sh
demo: setup
	.venv/bin/xval demo --out xval-demo --force
test:
	bash scripts/test.sh
regression:
	bash scripts/test.sh tests/integration/test_reference.py -m "not validate"
test-slow:
	bash scripts/test.sh -m "slow or validate"
bench: setup
	.venv/bin/python benchmarks/run_all.py
