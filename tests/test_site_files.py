"""Vehicle geometry and site layouts as parameters: validation (one-line errors naming the field,
the value and the fix), scenario files ([geometry], [site] inline, CSV, GeoJSON) and their round
trip through dump_scenario / load_scenario."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import trailersim as ts
from trailersim.errors import ParameterError, ScenarioFileError, SettingsError
from trailersim.files import dump_scenario, load_scenario, scenario_id
from trailersim.geometry import VehicleGeometry
from trailersim.geometry.site import MAX_OBSTACLES, Obstacle, Site

SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


def _file(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------------- geometry


def test_default_geometry_follows_the_parameters_and_an_explicit_one_stays():
    sc = ts.Scenario.paper()
    assert sc.geometry is None
    assert sc.vehicle_geometry == VehicleGeometry.for_params(sc.params)
    wide = sc.replace(params=sc.params.replace(b=0.1))
    assert wide.vehicle_geometry.tractor_width == pytest.approx(0.2)
    mine = VehicleGeometry.for_params(sc.params).replace(tractor_front=0.3)
    fixed = sc.replace(geometry=mine).replace(params=sc.params.replace(b=0.1))
    assert fixed.vehicle_geometry is mine


def test_geometry_does_not_enter_the_dynamics():
    sc = ts.Scenario.paper(duration=1.0)
    big = sc.replace(geometry=sc.vehicle_geometry.replace(tractor_width=0.5))
    a, b = ts.simulate(sc), ts.simulate(big)
    assert (a.q == b.q).all()


@pytest.mark.parametrize("field,value,fix", [
    ("tractor_width", -0.1, "> 0"),
    ("wheel_diameter", math.nan, "finite"),
    ("trailer_rear", 1e3, "at most 100 m"),
    ("tractor_front", True, "finite length"),
    ("trailer_track", "0.1", "finite length"),
])
def test_bad_geometry_is_refused_in_one_line_naming_field_value_and_fix(field, value, fix):
    with pytest.raises(ParameterError) as exc:
        VehicleGeometry.for_params(ts.VehicleParams.paper()).replace(**{field: value})
    line = _one_line(exc)
    assert f"VehicleGeometry.{field} = {value!r}" in line and fix in line


def test_a_body_without_length_is_refused():
    g = VehicleGeometry.for_params(ts.VehicleParams.paper())
    with pytest.raises(ParameterError) as exc:
        g.replace(trailer_front=0.0, trailer_rear=0.0)
    line = _one_line(exc)
    assert "trailer_front + trailer_rear = 0 m" in line and "> 0" in line


def test_scenario_refuses_a_geometry_or_site_of_the_wrong_type():
    with pytest.raises(SettingsError, match=r"Scenario.geometry = 'big' is invalid"):
        ts.Scenario(geometry="big")
    with pytest.raises(SettingsError, match=r"Scenario.site = \[\] is invalid"):
        ts.Scenario(site=[])


def test_unknown_geometry_key_in_a_file_is_refused_with_a_suggestion(tmp_path):
    path = _file(tmp_path, "[geometry]\ntractor_widht = 0.2\n")
    with pytest.raises(ScenarioFileError) as exc:
        load_scenario(path)
    line = _one_line(exc)
    assert "geometry.tractor_widht: unknown key" in line and "'tractor_width'" in line


def test_bad_geometry_value_in_a_file_names_the_key(tmp_path):
    path = _file(tmp_path, "[geometry]\ntrailer_width = -1\n")
    with pytest.raises(ScenarioFileError) as exc:
        load_scenario(path)
    assert "geometry.trailer_width: VehicleGeometry.trailer_width = -1.0" in _one_line(exc)


def test_geometry_table_completes_from_the_params_and_round_trips(tmp_path):
    path = _file(tmp_path, "[params]\nb = 0.08\n[geometry]\ntractor_front = 0.25\n")
    sc = load_scenario(path)
    want = VehicleGeometry.for_params(sc.params).replace(tractor_front=0.25)
    assert sc.geometry == want and sc.geometry.tractor_width == pytest.approx(0.16)
    back = load_scenario(dump_scenario(sc, tmp_path / "out.toml"))
    assert back == sc and scenario_id(back) == scenario_id(sc)


def test_no_geometry_and_no_site_leave_the_scenario_id_as_before():
    # the paper scenario's id from before [geometry] and [site] existed
    assert scenario_id(ts.Scenario.paper()) == "1fe52be28f3b04d4"


# ------------------------------------------------------------------------- site


def test_site_validation_messages():
    cases = [
        (dict(obstacles=[{"name": "a", "kind": "shelf", "polygon": SQUARE}]), "kind = 'shelf'"),
        (dict(obstacles=[{"name": "a", "kind": "rack", "polygon": SQUARE[:2]}]),
         "2 distinct points"),
        (dict(obstacles=[{"name": "a", "kind": "rack",
                          "polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}]), "Self-intersection"),
        (dict(obstacles=[{"name": "a", "kind": "rack", "polygon": [[0, 0], [1, math.inf],
                                                                    [1, 0]]}]),
         "polygon[1] = [1, inf]"),
        (dict(obstacles=[{"name": "a", "kind": "rack", "polygon": SQUARE}] * 2),
         "name 'a' is used more than once"),
        (dict(obstacles=[{"name": "a", "kind": "rack", "polygon": SQUARE, "colour": 1}]),
         "unknown key(s) ['colour']"),
        (dict(margin=-0.1), "Site.margin = -0.1"),
        (dict(obstacles="rack"), "Site.obstacles = 'rack'"),
    ]
    for kwargs, fragment in cases:
        with pytest.raises(SettingsError) as exc:
            Site(**kwargs)
        line = _one_line(exc)
        assert fragment in line, (fragment, line)


def test_site_sizes_are_bounded():
    many = [Obstacle(f"o{i}", "rack", SQUARE) for i in range(2)]
    with pytest.raises(SettingsError, match=f"at most {MAX_OBSTACLES}"):
        Site(obstacles=many * (MAX_OBSTACLES // 2 + 1))


def test_inline_csv_and_geojson_sites_read_the_same_obstacles_and_round_trip(tmp_path):
    (tmp_path / "s.csv").write_text(
        "# a rack and a wall\nName,Kind,X,Y\nrack A,rack,0,0\nrack A,rack,1,0\nrack A,rack,1,1\n"
        "rack A,rack,0,1\nwall,wall,2,0\nwall,wall,3,0\nwall,wall,3,0.1\n")
    (tmp_path / "s.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "rack A", "kind": "rack", "note": "x"},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 1],
                                                          [0, 0]]]}},
        {"type": "Feature", "properties": {"name": "wall", "kind": "wall"},
         "geometry": {"type": "MultiPolygon", "coordinates": [[[[2, 0], [3, 0], [3, 0.1, 5.0]]]]}},
    ]}))
    inline = ("[site]\nmargin = 0.05\n"
              "[[site.obstacles]]\nname = \"rack A\"\nkind = \"rack\"\n"
              "polygon = [[0, 0], [1, 0], [1, 1], [0, 1]]\n"
              "[[site.obstacles]]\nname = \"wall\"\nkind = \"wall\"\n"
              "polygon = [[2, 0], [3, 0], [3, 0.1]]\n")
    sites = [load_scenario(_file(tmp_path, body, f"{i}.toml")).site for i, body in enumerate([
        inline, "[site]\nmargin = 0.05\ncsv = \"s.csv\"\n",
        "[site]\nmargin = 0.05\ngeojson = \"s.geojson\"\n"])]
    assert sites[0] == sites[1] == sites[2]
    assert [o.name for o in sites[0].obstacles] == ["rack A", "wall"]
    sc = load_scenario(tmp_path / "2.toml")
    back = load_scenario(dump_scenario(sc, tmp_path / "out.toml"))
    assert back == sc and back.site.margin == 0.05


def test_geojson_polygon_with_a_hole_and_multipolygon_parts(tmp_path):
    (tmp_path / "h.geojson").write_text(json.dumps({"type": "Feature", "properties": {
        "name": "ring"}, "geometry": {"type": "Polygon", "coordinates": [
            [[0, 0], [4, 0], [4, 4], [0, 4]], [[1, 1], [3, 1], [3, 3], [1, 3]]]}}))
    site = load_scenario(_file(tmp_path, "[site]\ngeojson = \"h.geojson\"\n")).site
    (ring,) = site.obstacles
    assert ring.kind == "keep_out" and ring.geometry.area == pytest.approx(12.0)
    back = load_scenario(dump_scenario(ts.Scenario(site=site), tmp_path / "o.toml"))
    assert back.site == site


@pytest.mark.parametrize("name,content,fragment", [
    ("a.csv", "x,y\n0,0\n", "lacks a column of name, kind, x, y"),
    ("a.csv", "name,kind,x,y\na,rack,0,zero\n", "line 2: not a corner"),
    ("a.csv", "name,kind,x,y\na,rack,0,0\nb,rack,1,1\na,rack,2,2\n", "not consecutive"),
    ("a.csv", "name,kind,x,y\na,rack,0,0\na,wall,1,0\n", "one kind per obstacle"),
    ("a.geojson", "{not json", "not JSON"),
    ("a.geojson", '{"type": "Point", "coordinates": [0, 0]}', "type 'Point'"),
    ("a.geojson", '{"type": "FeatureCollection", "features": [{"type": "Feature", '
                  '"properties": {}, "geometry": {"type": "LineString", "coordinates": []}}]}',
     "feature 0: geometry type 'LineString'"),
    ("a.geojson", "[" * 100000 + "]" * 100000, "nested too deeply"),
    ("a.txt", "", "unknown site file type"),
])
def test_bad_site_files_are_refused_in_one_line(tmp_path, name, content, fragment):
    (tmp_path / name).write_text(content)
    key = "csv" if name.endswith((".csv", ".txt")) else "geojson"
    path = _file(tmp_path, f"[site]\n{key} = \"{name}\"\n")
    with pytest.raises(ScenarioFileError) as exc:
        load_scenario(path)
    line = _one_line(exc)
    assert f"site.{key}" in line and fragment in line, line


def test_unknown_site_key_and_bad_kind_in_a_file(tmp_path):
    for body, fragment in (
            ("[site]\nmargins = 0.1\n", "site.margins: unknown key"),
            ("[[site.obstacles]]\nname = \"a\"\nkind = \"shelf\"\npolygon = [[0, 0], [1, 0], "
             "[1, 1]]\n", "site.obstacles.0.kind: not one of \"wall\", \"rack\", \"keep_out\""),
            ("[site]\ncsv = \"missing.csv\"\n", "cannot read the site file")):
        with pytest.raises(ScenarioFileError) as exc:
            load_scenario(_file(tmp_path, body))
        assert fragment in _one_line(exc)


# ------------------------------------------------------------------------- large sites


def _triangles(n: int, name_length: int = 8, scale: float = 1.0) -> Site:
    """``n`` triangles (the most rings per vertex) named by ``name_length`` characters."""
    a, b = scale, scale * (1 + 2.0**-50)  # two numbers of 17 significant digits
    return Site([{"name": f"{i:07d}".ljust(name_length, "\x01"), "kind": "rack",
                  "polygon": [[a, a], [b, a], [a, b]]} for i in range(n)])


def test_a_site_of_many_vertices_is_written_beside_the_scenario_and_reads_back(tmp_path):
    from trailersim.files.scenario import INLINE_SITE_VERTICES, site_file_for

    site = _triangles(INLINE_SITE_VERTICES // 3 + 1)
    assert site.vertex_count > INLINE_SITE_VERTICES
    sc = ts.Scenario(site=Site(site.obstacles, margin=0.03, on_collision="continue"))
    path = dump_scenario(sc, tmp_path / "scenario.toml")
    beside = site_file_for(path)
    assert beside.name == "scenario.site.geojson" and beside.is_file()
    text = path.read_text()
    assert "obstacles" not in text and 'geojson = "scenario.site.geojson"' in text
    assert len(text.encode()) < 10_000  # the scenario file no longer grows with the site
    back = load_scenario(path)
    assert back.site == sc.site and scenario_id(back) == scenario_id(sc)
    doc = json.loads(beside.read_text())
    ring = doc["features"][0]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1]  # GeoJSON rings are closed (RFC 7946 §3.1.6)
    small = ts.Scenario(site=_triangles(3))
    dump_scenario(small, tmp_path / "small.toml")
    assert "[[site.obstacles]]" in (tmp_path / "small.toml").read_text()
    assert not site_file_for(tmp_path / "small.toml").exists()


def test_every_site_within_the_limits_is_written_within_the_read_caps(tmp_path):
    """The written files of the largest sites the limits allow fit the caps their reader
    applies: the bound of the caps' docstring (52 bytes a point, a closing point a ring,
    1.3 kB an obstacle) checked on sites of the longest coordinates (17 digits and a 3-digit
    exponent: 24 characters) and names (200 characters written 6 bytes each)."""
    from trailersim.files.inputs import MAX_SITE_FILE_BYTES
    from trailersim.files.scenario import site_file_for
    from trailersim.geometry.site import MAX_SITE_VERTICES

    point, obstacle = 52, 1300
    n = 4000
    worst = _triangles(n, name_length=200, scale=-1.2345678901234567e-100)
    assert {len(repr(v)) for o in worst.obstacles for p in o.polygon for v in p} == {24}
    path = dump_scenario(ts.Scenario(site=worst), tmp_path / "scenario.toml")
    size = site_file_for(path).stat().st_size
    assert size <= n * (obstacle + 4 * point) + 100
    assert path.stat().st_size < 10_000
    rings = MAX_SITE_VERTICES // 3
    bound = point * (MAX_SITE_VERTICES + rings) + obstacle * MAX_OBSTACLES + 100
    assert bound <= MAX_SITE_FILE_BYTES
    assert load_scenario(path).site == worst


def test_a_site_past_the_vertex_limit_is_refused_before_any_polygon_is_built(tmp_path,
                                                                               monkeypatch):
    from trailersim.geometry import site as site_module

    monkeypatch.setattr(site_module, "MAX_SITE_VERTICES", 50)
    built = []
    post_init = Obstacle.__post_init__
    monkeypatch.setattr(Obstacle, "__post_init__", lambda self: (built.append(self.name),
                                                                 post_init(self))[1])
    ring = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]  # 4 vertices, closed
    features = [{"type": "Feature", "properties": {"name": f"o{i}", "kind": "rack"},
                 "geometry": {"type": "Polygon", "coordinates": [ring]}} for i in range(13)]
    (tmp_path / "s.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                    "features": features}))
    rows = "".join(f"o{i},rack,{x},{y}\n" for i in range(13) for x, y in ring[:4])
    (tmp_path / "s.csv").write_text("name,kind,x,y\n" + rows)
    for key, name in (("geojson", "s.geojson"), ("csv", "s.csv")):
        with pytest.raises(ScenarioFileError) as exc:
            load_scenario(_file(tmp_path, f'[site]\n{key} = "{name}"\n'))
        line = _one_line(exc)
        assert f"site.{key}" in line and name in line and "more than 50 vertices" in line
        assert "simplify" in line and built == []
    with pytest.raises(SettingsError, match="more than 50 vertices"):
        Site([{"name": f"o{i}", "kind": "rack", "polygon": ring} for i in range(13)])
    assert built == []
    assert len(Site([{"name": f"o{i}", "kind": "rack", "polygon": ring}
                     for i in range(12)]).obstacles) == 12  # 48 vertices: the closing points
    #                                                          are not counted


def test_a_run_of_a_large_site_writes_a_folder_that_reads_back(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from trailersim.cli import main
    from trailersim.files import scenario as scenario_module
    from trailersim.output.read import read_folder

    monkeypatch.setattr(scenario_module, "INLINE_SITE_VERTICES", 3)
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", str(EXAMPLES / "site_bay.toml"), "--out", str(out),
                                    "--duration", "1", "--no-figures"])
    assert res.exit_code == 0, res.output
    assert (out / "scenario.site.geojson").is_file()
    folder = read_folder(out)
    assert folder.scenarios["passive"].site == load_scenario(EXAMPLES / "site_bay.toml").site
    manifest = json.loads((out / ".trailersim-files.json").read_text())
    assert "scenario.site.geojson" in manifest["files"]
