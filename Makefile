# robocap front door. `make demo` runs the graph, `make test` runs every check; both set everything up first.
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eu -o pipefail -c

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# ROS traffic stays on loopback; every make invocation gets its own domain unless one is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ifndef ROS_DOMAIN_ID
export ROS_DOMAIN_ID := $(shell echo $$(( $$$$ % 90 + 10 )))
endif
ENV := source $(BIN)/activate && source install/setup.bash

.PHONY: setup build demo test lint typecheck unit integration dataset bench bench-generator clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.txt
	touch $@

build: setup
	source $(BIN)/activate
	colcon build --event-handlers console_cohesion- 2>&1 | grep -v "byte-compiling is disabled" | tail -n 3

demo: build
	$(ENV)
	python scripts/demo.py

lint: setup
	$(BIN)/ruff check src tests

typecheck: build
	$(ENV)
	mypy src/robocap_msgs_py/robocap_msgs_py src/robocap_sim/robocap_sim \
	     src/robocap_segmenter/robocap_segmenter src/robocap_captioner/robocap_captioner tests

unit: build
	$(ENV)
	pytest -q -p no:cacheprovider src/robocap_msgs_py/test src/robocap_sim/test \
	       src/robocap_segmenter/test src/robocap_captioner/test

integration: build
	$(ENV)
	pytest -q -p no:cacheprovider tests

test: lint typecheck unit integration

dataset: build
	$(ENV)
	generate_dataset=$$(python -c "from ament_index_python import get_package_prefix as p; print(p('robocap_sim'))")/lib/robocap_sim/generate_dataset
	$$generate_dataset --episodes 50 --captions-per-episode 20 --seed 0 --out data/dataset --overwrite

bench-generator: build
	$(ENV)
	$$(python -c "from ament_index_python import get_package_prefix as p; print(p('robocap_sim'))")/lib/robocap_sim/bench_generator

bench: bench-generator

clean:
	rm -rf build install log
