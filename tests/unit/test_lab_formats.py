"""Lab files as lab software writes them: a corpus of .trc / .mot / .sto / ExternalLoads
variants made from a shared real recording imports to the same session within 1e-6; layouts
that used to stop the importer (name lines with empty trailing cells, header runs of tabs and
spaces) are read; bad input names the file and line; a C3D whose marker set lacks markers says
which and how to map them."""

from __future__ import annotations

import lab_corpus as corpus
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from services import lab
from services.cli.analysis import register
from services.lab.validation import realdata_dir

REAL = realdata_dir()
pytestmark = pytest.mark.skipif(not (REAL / "gaitalytics" / "test_small.c3d").exists(),
                                reason="shared real recordings not present")
TOL = 1e-6

TRC_VARIANTS = {
    "runs of tabs and spaces in the header": corpus.TrcStyle(header_sep=" \t  \t"),
    "name line with trailing empty cells": corpus.TrcStyle(trailing="\t\t\t\t\t\t"),
    "names separated by single tabs": corpus.TrcStyle(name_pad="\t"),
    "NumMarkers disagreeing": corpus.TrcStyle(num_markers_delta=2),
    "CRLF": corpus.TrcStyle(newline="\r\n"),
    "cm": corpus.TrcStyle(units="cm"),
    "m": corpus.TrcStyle(units="m"),
    "z up": corpus.TrcStyle(up="z"),
    "x up": corpus.TrcStyle(up="x"),
    "down along -y": corpus.TrcStyle(up="-y"),
    "no blank line": corpus.TrcStyle(blank_after_xyz=False),
}
MOT_VARIANTS = {
    "1_ground_force_v": corpus.MotStyle(naming="{k}_ground_force_", torque="{k}_ground_torque_"),
    "version 2 .sto": corpus.MotStyle(version=2),
    "inDegrees no, spaces, CRLF": corpus.MotStyle(in_degrees="no", sep="   ", newline="\r\n"),
    "torques about the origin, no point columns": corpus.MotStyle(points=False),
}


@pytest.fixture(scope="module")
def src():
    return corpus.source(REAL)


@pytest.fixture(scope="module")
def base(src, tmp_path_factory):
    rec, cols, data = src
    d = tmp_path_factory.mktemp("base")
    trc = corpus.trc(rec, d / "walk.trc", corpus.TrcStyle())
    mot = corpus.mot(cols, data, d / "grf.mot", corpus.MotStyle())
    return _session(trc, mot), rec


def _session(trc, mot, **kw):
    s = lab.lab_session(lab.read_opensim(trc, mot, **kw), height_m=1.58, mass_kg=63.6)
    return s.arrays(), s


def test_the_base_matches_the_c3d_import(base):
    (arrays, s), rec = base
    c3d = lab.lab_session(lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d"))
    assert s.num_frames == c3d.num_frames
    assert np.abs(s.truth["truth_root_pos"] - c3d.truth["truth_root_pos"]).max() < 1e-3


@pytest.mark.parametrize("name", list(TRC_VARIANTS))
def test_trc_variant_imports_to_the_same_session(name, src, base, tmp_path):
    rec, cols, data = src
    st = TRC_VARIANTS[name]
    trc = corpus.trc(rec, tmp_path / "walk.trc", st)
    mot = corpus.mot(cols, data, tmp_path / "grf.mot", corpus.MotStyle(up=st.up))
    arrays, s = _session(trc, mot)
    assert corpus.max_difference(arrays, base[0][0]) < TOL
    if st.num_markers_delta:
        assert "NumMarkers" in s.meta.notes and "using the data" in s.meta.notes


@pytest.mark.parametrize("name", list(MOT_VARIANTS))
def test_mot_variant_imports_to_the_same_session(name, src, base, tmp_path):
    rec, cols, data = src
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle())
    st = MOT_VARIANTS[name]
    mot = corpus.mot(cols, data, tmp_path / ("grf.sto" if st.version == 2 else "grf.mot"), st)
    arrays, _ = _session(trc, mot)
    assert corpus.max_difference(arrays, base[0][0]) < TOL


def test_plates_assigned_to_feet_by_name_or_by_external_loads(src, base, tmp_path):
    """r_/l_ identifiers and an ExternalLoads .xml applying plates to calcn_r / calcn_l give
    the same session; it agrees with the geometric assignment of the unassigned file."""
    rec, cols, data = src
    feet = corpus.plate_feet(rec, cols, data)
    assert sorted(feet.values()) == [0, 1, 1]  # the three plates stepped on
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle())
    seen = {0: 0, 1: 0}
    sided = {}
    for k, side in sorted(feet.items()):
        seen[side] += 1
        n = seen[side]
        sided[k] = f"{'lr'[side]}_ground_force{n if n > 1 else ''}_"
    by_name = corpus.mot(cols, data, tmp_path / "sided.mot", corpus.MotStyle(sided=sided))
    a_name, s_name = _session(trc, by_name)
    plain = corpus.mot(cols, data, tmp_path / "plain.mot",
                       corpus.MotStyle(sided={k: f"p{k}_ground_force_" for k in feet}))
    xml = corpus.external_loads_xml(tmp_path / "loads.xml", {
        f"p{k}_ground_force_v": f"calcn_{'lr'[s]}" for k, s in feet.items()})
    a_xml, s_xml = _session(trc, plain, loads=xml)
    assert corpus.max_difference(a_name, a_xml) < TOL
    rec_xml = lab.read_opensim(trc, plain, loads=xml)
    assert {p.name: p.side for p in rec_xml.plates if p.side is not None} == {
        f"p{k}_ground_force_v": s for k, s in feet.items()}
    base_grf = base[0][1].truth["truth_grf"]
    both = np.isfinite(base_grf) & np.isfinite(s_xml.truth["truth_grf"])
    assert both.sum() >= 0.9 * np.isfinite(base_grf).sum()
    d = s_xml.truth["truth_grf"][both] - base_grf[both]
    assert np.abs(d).max() < 1e-6


def test_external_loads_errors_name_the_problem(src, tmp_path):
    rec, cols, data = src
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle())
    mot = corpus.mot(cols, data, tmp_path / "grf.mot", corpus.MotStyle())
    xml = corpus.external_loads_xml(tmp_path / "loads.xml", {"nope_v": "calcn_r"})
    with pytest.raises(lab.LabImportError, match="nope_v are not columns of grf.mot"):
        lab.read_opensim(trc, mot, loads=xml)
    xml.write_text("<OpenSimDocument><ExternalLoads><objects><ExternalForce name='a'>"
                   "<applied_to_body>pelvis</applied_to_body><force_identifier>ground_force1_v"
                   "</force_identifier></ExternalForce></objects></ExternalLoads>"
                   "</OpenSimDocument>")
    with pytest.raises(lab.LabImportError, match="left or right applied_to_body"):
        lab.read_opensim(trc, mot, loads=xml)
    xml.write_text("<not xml")
    with pytest.raises(lab.LabImportError, match="not valid XML"):
        lab.read_opensim(trc, mot, loads=xml)


def test_bad_lines_are_named(src, tmp_path):
    rec, cols, data = src
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle())
    lines = trc.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split("\t")[4], "12,5x")
    bad = tmp_path / "bad.trc"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(lab.LabImportError, match=r"bad.trc, line 11: unreadable number"):
        lab.read_trc(bad)
    lines = trc.read_text().splitlines()
    lines[2] = lines[2].replace("mm", "inches")
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(lab.LabImportError, match="line 3: Units 'inches'"):
        lab.read_trc(bad)
    mot = corpus.mot(cols, data, tmp_path / "grf.mot", corpus.MotStyle())
    mlines = mot.read_text().splitlines()
    mlines[20] = "\t".join(mlines[20].split("\t")[:5])
    badm = tmp_path / "bad.mot"
    badm.write_text("\n".join(mlines) + "\n")
    with pytest.raises(lab.LabImportError, match=r"bad.mot, line 21: 5 values for 37 columns"):
        lab.read_mot(badm)
    mlines = mot.read_text().splitlines()
    mlines[1] = "version=7"
    badm.write_text("\n".join(mlines) + "\n")
    with pytest.raises(lab.LabImportError, match="version '7'"):
        lab.read_mot(badm)


def test_c3d_marker_set_error_lists_missing_markers_and_a_mapping_fixes_it(tmp_path):
    rec = lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d")
    base = lab.lab_session(rec)
    renamed = lab.read_c3d(REAL / "gaitalytics" / "test_small.c3d")
    renamed.markers = {{"LKNE": "L_Knee", "RHEE": "R_Heel"}.get(k, k): v
                       for k, v in renamed.markers.items()}
    with pytest.raises(lab.LabImportError) as e:
        lab.lab_session(renamed, marker_set="plug_in_gait")
    msg = str(e.value)
    assert "left_knee (looked for LKNE" in msg and "right_heel (looked for RHEE" in msg
    assert "L_Knee" in msg and "--marker-set" in msg
    text = (lab.MARKER_SET_DIR / "plug_in_gait.yaml").read_text()
    text = text.replace("left_knee: [LKNE", "left_knee: [L_Knee, LKNE").replace(
        "right_heel: [RHEE", "right_heel: [R_Heel, RHEE")
    assert "L_Knee" in text and "R_Heel" in text
    mine = tmp_path / "my_lab.yaml"
    mine.write_text(text)
    s = lab.lab_session(renamed, marker_set=mine)
    assert corpus.max_difference(s.arrays(), base.arrays()) < TOL


def test_import_opensim_command_warns_and_takes_external_loads(src, tmp_path):
    rec, cols, data = src
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle(num_markers_delta=-3))
    mot = corpus.mot(cols, data, tmp_path / "grf.mot", corpus.MotStyle())
    feet = corpus.plate_feet(rec, cols, data)
    xml = corpus.external_loads_xml(tmp_path / "loads.xml", {
        f"ground_force{k}_v": f"calcn_{'lr'[s]}" for k, s in feet.items()})
    app = typer.Typer()
    register(app)
    out = tmp_path / "s.npz"
    r = CliRunner().invoke(app, ["import", "opensim", str(trc), str(mot), "--out", str(out),
                                 "--height", "1.58", "--mass", "63.6", "--loads", str(xml)])
    assert r.exit_code == 0, r.output
    assert "warning: walk.trc: NumMarkers 108 in the header" in r.output


def test_a_name_line_disagreeing_with_the_data_is_warned_and_the_data_kept(src, tmp_path):
    """Names missing from the name line: the data's markers are kept, the unnamed ones called
    M<k>; extra names are ignored. Both are warnings, not errors."""
    from services.formats.opensim import read_trc

    rec, _, _ = src
    trc = corpus.trc(rec, tmp_path / "walk.trc", corpus.TrcStyle())
    lines = trc.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n]
    _, want, _ = read_trc(trc)
    for line, n_named, says in (
            ("Frame#\tTime\t" + "\t\t\t".join(names[:-2]), len(names) - 2,
             "unnamed markers called M"),
            (lines[3] + "\t\tEXTRA1\t\tEXTRA2", len(names), "extra names ignored")):
        bad = tmp_path / "names.trc"
        bad.write_text("\n".join([*lines[:3], line, *lines[4:]]) + "\n")
        notes: list[str] = []
        _, got, _ = read_trc(bad, notes)
        assert len(got) == len(want) and list(got)[:n_named] == names[:n_named]
        for a, b in zip(got.values(), want.values(), strict=True):
            np.testing.assert_array_equal(a, b)
        assert len(notes) == 1 and says in notes[0] and "names.trc" in notes[0], notes
