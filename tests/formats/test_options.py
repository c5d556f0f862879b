"""Each format's typed options: built in one place, and an option a format does not take is refused."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from surgcli import formats
from surgcli.cli import app
from surgcli.errors import UsageError
from surgcli.formats.base import ReadOptions, read_options
from surgcli.formats.jigsaws import JigsawsFormat, JigsawsOptions
from surgcli.formats.rlds import RldsFormat, RldsOptions
from surgcli.ingest import ingest, ingest_to
from tests.helpers import SurgRunner, assert_one_error

#: A value of each option (what a user would give); the reader never sees it when it is refused.
VALUES = {"lenient": True, "demo": "d", "clock": "/PSM1/measured_cp", "rate": 5.0, "tolerance": 0.01,
          "max_samples": 100, "arm": "psm1", "topic": "measured_cp", "column_map": "map.json", "split": "train",
          "images": "embed", "state_names": ["a"], "action_names": ["b"], "calib": ["c.yaml"],
          "kinematics": "k.parquet"}
#: The same options on the command line (``surg ingest``); ``tolerance`` is the library's only.
FLAGS = {"lenient": ["--lenient"], "demo": ["--demo", "d"], "clock": ["--clock", "/PSM1/measured_cp"],
         "rate": ["--rate", "5"], "max_samples": ["--max-samples", "100"], "arm": ["--arm", "psm1"],
         "topic": ["--topic", "measured_cp"], "split": ["--split", "train"], "images": ["--images", "embed"],
         "state_names": ["--state-names", "a"], "action_names": ["--action-names", "b"]}

#: What each format takes, stated here so that a change to a format's options is a visible change.
TAKES = {
    "lerobot": ["lenient", "images", "state_names", "action_names"],
    "jigsaws": ["lenient"],
    "dvrk-csv": ["clock", "rate", "tolerance", "max_samples", "lenient", "demo", "column_map", "arm", "topic"],
    "dvrk-bag": ["clock", "rate", "tolerance", "max_samples", "lenient", "demo"],
    "ros2-mcap": ["clock", "rate", "tolerance", "max_samples", "lenient", "demo"],
    "rlds": ["rate", "split", "images", "state_names", "action_names"],
    "stereo-video": ["demo", "rate", "calib", "kinematics"],
    "stereo-images": ["demo", "rate", "calib", "kinematics", "lenient"],
}
REFUSED = [(f, o) for f in TAKES for o in VALUES if o not in TAKES[f]]


def test_every_format_declares_a_frozen_options_dataclass():
    assert sorted(TAKES) == sorted(formats.names())
    for name in formats.names():
        cls = formats.get_format(name).options_type
        assert issubclass(cls, ReadOptions) and cls is not ReadOptions
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen  # type: ignore[attr-defined]
        assert cls.names() == TAKES[name], name
        opts = cls()
        assert opts.given() == {}  # every default means "not given"
        with pytest.raises(dataclasses.FrozenInstanceError):
            opts.__setattr__(cls.names()[0], VALUES[cls.names()[0]])
    assert set(VALUES) == {o for t in TAKES.values() for o in t}  # every option is some format's


@pytest.mark.parametrize("fmt, option", REFUSED)
def test_the_library_refuses_an_option_the_format_does_not_take(tmp_path: Path, fmt: str, option: str):
    out = tmp_path / "o.parquet"
    for call in (lambda: ingest([tmp_path], format=fmt, **{option: VALUES[option]}),
                 lambda: ingest_to([tmp_path], out, format=fmt, **{option: VALUES[option]})):
        with pytest.raises(UsageError) as e:
            call()
        assert str(e.value) == (f"{option}: the {fmt} format takes no {option} "
                                f"(it takes: {', '.join(TAKES[fmt])})")
        assert e.value.param == option and "\n" not in str(e.value)
    assert not out.exists()


CLI_REFUSED = [(f, o) for f, o in REFUSED if o in FLAGS]


@pytest.mark.parametrize("fmt, option", CLI_REFUSED)
def test_the_command_line_refuses_a_flag_the_format_does_not_take(tmp_path: Path, fmt: str, option: str):
    out = tmp_path / "o.parquet"
    res = SurgRunner().invoke(app, ["ingest", str(tmp_path), "--format", fmt, *FLAGS[option], "-o", str(out)])
    flag = FLAGS[option][0]
    line = assert_one_error(res, 2, f"{flag}: the {fmt} format takes no {option} (it takes: ")
    assert line.startswith(f"surg: error: {flag}: ")
    assert not out.exists()


def test_a_format_takes_its_own_options(sample_data: Path):
    t = ingest([sample_data / "jigsaws" / "Suturing" / "kinematics" / "AllGestures" / "Suturing_B001.txt"],
               lenient=True, rate=None, demo=None)  # None and False are "not given", whatever the format
    assert len(t.df) > 0
    assert read_options(JigsawsFormat(), lenient=False, split=None) == JigsawsOptions()
    assert read_options(RldsFormat(), {"rate": 5.0}, split="train") == RldsOptions(rate=5.0, split="train")


def test_another_formats_options_are_checked_again():
    opts = RldsOptions(images="embed")
    assert read_options(RldsFormat(), opts) is opts
    with pytest.raises(UsageError, match=r"^images: the jigsaws format takes no images \(it takes: lenient\)$"):
        read_options(JigsawsFormat(), opts)
    assert read_options(JigsawsFormat(), RldsOptions()) == JigsawsOptions()  # nothing given, nothing refused


def test_a_misspelt_option_is_refused_not_ignored(tmp_path: Path):
    with pytest.raises(UsageError, match=r"^rat: the jigsaws format takes no rat \(it takes: lenient\)$"):
        ingest([tmp_path], format="jigsaws", rat=5.0)


SAMPLE = Path(__file__).resolve().parents[2] / "sample_data"


def _refused(tmp_path: Path, make):
    (tmp_path / "a-file").write_text("")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    return make(tmp_path)


@pytest.mark.parametrize("library, cli, error, text, flag_text", [
    (lambda d: ingest([SAMPLE / "ros" / "psm_pair.bag"], clock="/PSM9/measured_cp"),
     lambda d: ["ingest", str(SAMPLE / "ros" / "psm_pair.bag"), "--clock", "/PSM9/measured_cp"],
     UsageError, "`clock` /PSM9/measured_cp: no such CRTK topic", "--clock /PSM9/measured_cp: no such CRTK topic"),
    (lambda d: ingest([d / "other.csv"]), lambda d: ["ingest", str(d / "other.csv")],
     UsageError, "give `column_map` (see docs/schema.md)", "give --column-map (see docs/schema.md)"),
    (lambda d: ingest([SAMPLE / "rlds" / "suture_sim" / "1.0.0"], images=d / "a-file"),
     lambda d: ["ingest", str(SAMPLE / "rlds" / "suture_sim" / "1.0.0"), "--images", str(d / "a-file")],
     UsageError, "`images` ", ("--images ", ": expected skip, embed or a folder;")),
])
def test_messages_name_parameters_and_the_command_line_reads_flags(tmp_path, library, cli, error, text, flag_text):
    with pytest.raises(error) as e:
        _refused(tmp_path, library)
    assert text in str(e.value) and "--" not in str(e.value).replace(str(tmp_path), "")
    res = SurgRunner().invoke(app, [*_refused(tmp_path, cli), "-o", str(tmp_path / "o.parquet")])
    first, *more = flag_text if isinstance(flag_text, tuple) else (flag_text,)
    line = assert_one_error(res, 2, first)
    assert all(m in line for m in more), line


def test_a_native_dataset_is_named_by_its_option(tmp_path: Path):
    from surgcli.errors import DataError
    from surgcli.sync.align import align_native

    with pytest.raises(DataError, match=r"ingest with `native` writes one\)$"):
        align_native(native=tmp_path)
    res = SurgRunner().invoke(app, ["align", str(tmp_path), "-o", str(tmp_path / "o.parquet")])
    assert_one_error(res, 1, "ingest with --native writes one)")
