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
ENV := set +u && source $(BIN)/activate && source install/setup.bash && set -u

.PHONY: setup build demo test lint typecheck unit integration dataset train eval verify-bundle bench bench-generator bench-live bench-end bench-end-live bench-accuracy bench-robot-like bench-segmenter-process bench-bag-round-trip params clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	# (pip names every local index folder this machine lacks; those lines are noise)
	$(BIN)/pip install --quiet --upgrade pip 2> >(grep -v "^WARNING: Location" >&2)
	$(BIN)/pip install --quiet -r requirements.txt 2> >(grep -v "^WARNING: Location" >&2)
	touch $@

build: setup
	source $(BIN)/activate
	colcon build --event-handlers console_cohesion- 2>&1 | grep -v "byte-compiling is disabled" | tail -n 3

demo: build
	$(ENV)
	scripts/ros2run robocap_captioner demo

lint: setup
	$(BIN)/ruff check conftest.py src tests

typecheck: build
	$(ENV)
	mypy conftest.py src/robocap_msgs_py/robocap_msgs_py src/robocap_data/robocap_data src/robocap_sim/robocap_sim \
	     src/robocap_segmenter/robocap_segmenter src/robocap_captioner/robocap_captioner src/*/test tests

# Tests run in parallel (pytest-xdist). The cross-package tests mostly wait for simulated actions, so three workers
# share the two cores well; each worker has its own block of ROS domains (tests/conftest.py).
unit: build
	$(ENV)
	pytest -q -p no:cacheprovider -n 2 --durations=8 src/robocap_msgs_py/test src/robocap_data/test \
	       src/robocap_sim/test src/robocap_segmenter/test src/robocap_captioner/test

# Tests marked `alone` stream a robot's full-size camera through one Python process and run by themselves afterwards:
# beside two other workers on two cores, the best-effort 640x480 images broke off for seconds (a lost action).
integration: build
	$(ENV)
	pytest -q -p no:cacheprovider -n 3 --dist loadgroup --durations=12 -m "not alone" tests
	pytest -q -p no:cacheprovider --durations=3 -m alone tests

test: lint typecheck unit integration

dataset: build
	$(ENV)
	scripts/ros2run robocap_sim generate_dataset --episodes 50 --captions-per-episode 20 --seed 0 \
	    --out data/dataset --overwrite

# The shipped bundle's recipe (src/robocap_captioner/models/README.md): 250 segments closed in continuous runs of 10
# actions (stream mode), as the live graph sees actions.
train: build
	$(ENV)
	test -f data/dataset_250_stream/manifest.json || scripts/ros2run robocap_sim generate_dataset --mode stream \
	    --stream-group 10 --episodes 250 --captions-per-episode 20 --seed 2000 --out data/dataset_250_stream
	scripts/ros2run robocap_captioner train --dataset data/dataset_250_stream --out out/models/default \
	    --variant implicit --seed 0 --fresh 25 --fresh-seed 1000

eval: build
	$(ENV)
	test -f data/dataset/manifest.json || scripts/ros2run robocap_sim generate_dataset --episodes 50 \
	    --captions-per-episode 20 --seed 0 --out data/dataset
	scripts/ros2run robocap_captioner evaluate --dataset data/dataset --out out/eval

# Fully right vs training episodes for every variant (not part of `make eval`: the paper variants at 250 episodes
# train for a long time on 2 cores). Pool: the 250 episodes of `make train`; test: 50 episodes of seed 5 (untuned).
# SIZES=10,25 VARIANTS=reference,slots REPEATS=3 narrow it; `--merge` pools separate runs into one curve.
.PHONY: learning-curve
learning-curve: build
	$(ENV)
	test -f data/dataset_250/manifest.json || scripts/ros2run robocap_sim generate_dataset --episodes 250 \
	    --captions-per-episode 20 --seed 2000 --out data/dataset_250
	test -f data/dataset_seed5/manifest.json || scripts/ros2run robocap_sim generate_dataset --episodes 50 \
	    --captions-per-episode 20 --seed 5 --out data/dataset_seed5
	python -m robocap_captioner.learning_curve --pool data/dataset_250 --test data/dataset_seed5 \
	    --out out/learning_curve $(if $(SIZES),--sizes $(SIZES)) $(if $(VARIANTS),--variants $(VARIANTS)) \
	    $(if $(REPEATS),--repeats $(REPEATS))

# Before changing the shipped bundle or the training code: retrain the shipped recipe, compare its recorded metrics.
# It regenerates the bundle's dataset; `make verify-bundle DATASET=data/dataset_250_stream` reuses one with the same
# episodes.
verify-bundle: build
	$(ENV)
	scripts/ros2run robocap_captioner verify_bundle --json out/verify_bundle.json $(if $(DATASET),--dataset $(DATASET))

bench-generator: build
	$(ENV)
	scripts/ros2run robocap_sim bench_generator

bench-live: build
	$(ENV)
	scripts/ros2run robocap_captioner bench_live

# How soon an action is known to have ended without executive hints (end-pose model vs stillness only), on
# simulator seeds no training used. Needs the bundle's end-pose model, or DATASET= to fit one (its training set).
bench-end: build
	$(ENV)
	scripts/ros2run robocap_sim bench_end $(if $(DATASET),--dataset $(DATASET))

# The same live: caption latency after the end of motion with and without hints, split/merged/lost, at real time
# (about 35 min on 2 loaded cores). DATASET= fits the end-pose model into a temporary copy of the bundle (for a bundle without one).
bench-end-live: build
	$(ENV)
	scripts/ros2run robocap_captioner bench_end_live --out docs/results/bench/end_live \
	    $(if $(DATASET),--end-pose-dataset $(DATASET))

# Live captions against offline ones on the same closed actions and against ground truth, with and without boundary
# hints: 5 seeds no training used x 40 actions per pass at x5 (about 37 min on 2 cores). MODEL=DIR scores another
# bundle, OUT=FILE.json writes elsewhere (default docs/results/bench/accuracy.json, the shipped bundle's figures).
bench-accuracy: build
	$(ENV)
	python -m robocap_captioner.bench_accuracy $(if $(MODEL),--model $(MODEL)) \
	    --out $(if $(OUT),$(OUT),docs/results/bench/accuracy.json)

# Live accuracy and latency on robot-like streams (50 Hz joints and odometry, 15 Hz 640x480 camera) vs lockstep
# topics, same seeds. SEEDS=, ACTIONS= and MODES= (lockstep,robot_like,robot_like_batched) narrow it (default 2 seeds
# x 40 actions per mode; `python -m robocap_captioner.bench_robot_like --merge A.json B.json --lockstep-from
# docs/results/bench/accuracy.json` pools runs made one seed at a time; robot-like runs at x2: 170-220 s per 10
# actions on 2 cores on a loaded day, 2026-12-20).
bench-robot-like: build
	$(ENV)
	python -m robocap_captioner.bench_robot_like $(if $(SEEDS),--seeds $(SEEDS)) $(if $(ACTIONS),--actions $(ACTIONS)) \
	    $(if $(MODES),--modes $(MODES))

# The live segmenter's whole-process CPU per frame on robot-like streams at real time, against a node that only takes
# the same streams from DDS (about 9 min: 3 cases x 2 subjects x (60 s + warm-up)).
bench-segmenter-process: build
	$(ENV)
	python -m robocap_captioner.bench_segmenter_process

# Record a robot-like bag (200 actions, JPEG camera), write its captions CSV, train a bundle from it (`train --bag`)
# and caption robot-like streams of 5 other seeds live with it and with the shipped bundle (about 40 min on 2 cores;
# TRAIN_ACTIONS=12 EVAL_ACTIONS=2 for a quick look at the path).
bench-bag-round-trip: build
	$(ENV)
	python -m robocap_captioner.bench_bag_round_trip $(if $(TRAIN_ACTIONS),--train-actions $(TRAIN_ACTIONS)) \
	    $(if $(EVAL_ACTIONS),--eval-actions $(EVAL_ACTIONS)) $(if $(WORK),--work $(WORK)) $(if $(OUT),--out $(OUT))

bench: bench-generator bench-live

# The params YAML files and README/BAGS.md parameter tables, generated from the config dataclasses (a test checks
# that they are up to date).
params: build
	$(ENV)
	scripts/generate_params

clean:
	rm -rf build install log
