# A surg pipeline in make: raw JIGSAWS trials -> demonstrations -> gesture segments -> DMP action
# library -> a rollout to a new goal, a LeRobot dataset and scores. Each step is rebuilt only when
# its inputs change; every output is written atomically, so an interrupted run leaves nothing stale.
#
#   make -f examples/pipeline.mk DATA=sample_data/jigsaws OUT=out/pipeline ACTION=Suturing_B001/3
SURG ?= surg
DATA ?= sample_data/jigsaws
OUT ?= out/pipeline
ACTION ?= Suturing_B001/3
TRIALS := $(wildcard $(DATA)/*/kinematics/AllGestures/*.txt) $(wildcard $(DATA)/*/transcriptions/*.txt)

all: $(OUT)/library.json $(OUT)/rollout.parquet $(OUT)/motion-vs-gestures.json $(OUT)/lerobot

$(OUT)/demos.parquet: $(TRIALS)
	@mkdir -p $(@D)
	$(SURG) ingest $(DATA) -o $@ --jobs 0

$(OUT)/gestures.parquet: $(OUT)/demos.parquet
	$(SURG) segment $< --method annotations -o $@

$(OUT)/motion.parquet: $(OUT)/demos.parquet
	$(SURG) segment $< --method motion -o $@

$(OUT)/motion-vs-gestures.json: $(OUT)/motion.parquet $(OUT)/gestures.parquet
	$(SURG) eval segments $^ --json > $@.tmp && mv $@.tmp $@

$(OUT)/library.json: $(OUT)/demos.parquet $(OUT)/gestures.parquet
	$(SURG) learn-dmp $^ --arm psmr -o $@

$(OUT)/rollout.parquet: $(OUT)/library.json
	$(SURG) rollout $< --action $(ACTION) -o $@

$(OUT)/lerobot: $(OUT)/demos.parquet $(OUT)/gestures.parquet
	$(SURG) export $< --format lerobot-v3.0 --segments $(OUT)/gestures.parquet -o $@

.PHONY: all
