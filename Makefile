# surgcli — set-up and the main pipeline. `make demo` and `make test` do all the set-up.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SURG := $(BIN)/surg
OUT ?= out
SAMPLE := sample_data

.PHONY: demo test lint bench sample-data clean venv figures

$(BIN)/activate:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/activate pyproject.toml
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@

venv: $(VENV)/.installed

# The main pipeline on the embedded sample data.
demo: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(SURG) ingest $(SAMPLE)/jigsaws -o $(OUT)/demos.parquet
	$(SURG) info $(OUT)/demos.parquet
	$(SURG) segment $(OUT)/demos.parquet --method annotations -o $(OUT)/segments.parquet
	$(SURG) segment $(OUT)/demos.parquet --method model --model jigsaws-suturing -o $(OUT)/gestures.parquet
	$(SURG) learn-dmp $(OUT)/demos.parquet $(OUT)/segments.parquet --arm psmr -o $(OUT)/library.json
	$(SURG) ingest $(SAMPLE)/jigsaws -o $(OUT)/scale_demos/ --jobs 2
	$(SURG) learn-dmp $(OUT)/scale_demos $(OUT)/segments.parquet --arm psmr -o $(OUT)/scale_library.json --jobs 2
	$(SURG) rollout $(OUT)/library.json --action Suturing_B001/3 --goal 0.1224,0.0462,0.1381 --keep-speed \
	    -o $(OUT)/g2_new_goal.parquet
	$(SURG) rollout $(OUT)/library.json --sequence Suturing_B001/3,Suturing_B001/4,Suturing_B001/5 \
	    -o $(OUT)/g2_g3_g6.parquet
	$(SURG) learn-dmp $(OUT)/demos.parquet $(OUT)/segments.parquet --arm psmr \
	    --objects $(SAMPLE)/dmp/objects.parquet --target G2=needle -o $(OUT)/needle_library.parquet
	$(SURG) rollout $(OUT)/needle_library.parquet --action Suturing_B001/3 \
	    --frame 0.135,0.06,0.1,0,0,0.43496553411123023,0.9004471023526769 -o $(OUT)/g2_moved_needle.parquet
	$(SURG) export $(OUT)/library.json -o $(OUT)/library.parquet
	$(SURG) export $(OUT)/library.parquet -o $(OUT)/library_back.json
	cmp $(OUT)/library.json $(OUT)/library_back.json
	$(SURG) info $(OUT)/library.parquet
	$(SURG) segment $(OUT)/demos.parquet --method motion -o $(OUT)/motion.parquet
	$(SURG) eval segments $(OUT)/motion.parquet $(OUT)/segments.parquet
	$(SURG) segment $(SAMPLE)/segment/clamp.parquet --method phases --gripper state_3 -o $(OUT)/phases.parquet
	$(SURG) eval segments $(OUT)/phases.parquet $(SAMPLE)/segment/clamp_phases.parquet
	$(SURG) ingest $(SAMPLE)/dvrk_csv/PSM1-measured_cp.csv $(SAMPLE)/dvrk_csv/PSM1-setpoint_cp.csv \
	    $(SAMPLE)/dvrk_csv/PSM1_jaw_measured_js.csv -o $(OUT)/dvrk.parquet
	$(SURG) ingest $(SAMPLE)/dvrk_csv/custom.csv --column-map $(SAMPLE)/dvrk_csv/custom.map.json -o $(OUT)/custom.parquet
	$(SURG) info $(OUT)/dvrk.parquet
	$(SURG) ingest $(SAMPLE)/ros/psm_pair.bag -o $(OUT)/bag.parquet
	$(SURG) ingest $(SAMPLE)/ros/psm_pair_mcap -o $(OUT)/mcap.parquet
	$(SURG) info $(OUT)/mcap.parquet
	$(SURG) ingest $(SAMPLE)/rlds/suture_sim/1.0.0 -o $(OUT)/rlds.parquet
	$(SURG) info $(OUT)/rlds.parquet
	$(SURG) export $(OUT)/bag.parquet --format lerobot-v2.1 --fps 100 -o $(OUT)/lerobot-bag-v2.1
	$(SURG) export $(OUT)/bag.parquet --format lerobot-v3.0 --fps 100 -o $(OUT)/lerobot-bag-v3.0
	$(SURG) export $(OUT)/rlds.parquet --format lerobot-v2.1 -o $(OUT)/lerobot-rlds-v2.1
	$(SURG) export $(OUT)/rlds.parquet --format lerobot-v3.0 -o $(OUT)/lerobot-rlds-v3.0
	$(SURG) ingest $(SAMPLE)/lerobot/video --format stereo-video -o $(OUT)/lerobot-frames.parquet
	$(SURG) export $(OUT)/demos.parquet --format lerobot-v2.1 --segments $(OUT)/segments.parquet \
	    --frames $(OUT)/lerobot-frames.parquet -o $(OUT)/lerobot-jigsaws-v2.1
	$(SURG) export $(OUT)/demos.parquet --format lerobot-v3.0 --segments $(OUT)/segments.parquet \
	    --frames $(OUT)/lerobot-frames.parquet -o $(OUT)/lerobot-jigsaws-v3.0
	$(SURG) score-cut $(SAMPLE)/score/cuts/cut_offset3.csv --center 0,0 --overlay $(OUT)/cut_overlay.png
	$(SURG) eval repeatability $(SAMPLE)/score/trials.csv
	$(SURG) eval insertion $(SAMPLE)/score/human.csv $(SAMPLE)/score/robot.csv
	$(SURG) calibrate-stereo --left '$(SAMPLE)/stereo/boards/left*.jpg' --right '$(SAMPLE)/stereo/boards/right*.jpg' \
	    --board 9x6 --square 0.015 -o $(OUT)/stereo.yaml
	$(SURG) triangulate $(SAMPLE)/stereo/needle/left.jpg $(SAMPLE)/stereo/needle/right.jpg \
	    --calib $(SAMPLE)/stereo/calib.yaml --json --overlay $(OUT)/needle_overlay.png
	$(SURG) triangulate $(SAMPLE)/stereo/ring/left.jpg $(SAMPLE)/stereo/ring/right.jpg \
	    --calib $(SAMPLE)/stereo/calib.yaml --target circle --json
	$(SURG) triangulate $(SAMPLE)/stereo/targets/left.jpg $(SAMPLE)/stereo/targets/right.jpg \
	    --calib $(SAMPLE)/stereo/calib.yaml --target targets --region-preset tissue
	$(SURG) ingest $(SAMPLE)/stereo/seq --calib $(SAMPLE)/stereo/calib.yaml --rate 30 -o $(OUT)/frames.parquet
	$(SURG) triangulate $(OUT)/frames.parquet -o $(OUT)/needle_objects.parquet
	$(SURG) calibrate-pnp $(SAMPLE)/stereo/pnp_points.csv --calib $(SAMPLE)/stereo/calib.yaml -o $(OUT)/camera_from_base.json

test: $(VENV)/.installed
	$(BIN)/python -m pytest -q -n 2 tests

lint: $(VENV)/.installed
	$(BIN)/ruff check surgcli tests benchmarks scripts
	$(BIN)/mypy surgcli
	$(BIN)/mypy --explicit-package-bases benchmarks scripts/train_bundled_models.py scripts/dmp_chains.py

bench: $(VENV)/.installed
	$(BIN)/pip install --quiet -e '.[dev,bench]'
	$(BIN)/python benchmarks/run.py --readme

# The README's figures (docs/img/) from sample_data/.
figures: $(VENV)/.installed
	$(BIN)/python scripts/score_figures.py docs/img

sample-data: $(VENV)/.installed
	$(BIN)/python scripts/make_sample_data.py $(SAMPLE)

clean:
	rm -rf $(OUT) .pytest_cache
