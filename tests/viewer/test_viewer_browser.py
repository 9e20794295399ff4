"""/viewer in a real headless Chromium (Playwright): what it draws is what the API answers.

Each test loads the page from a live server, records every request the page makes, reads
the SVG back and maps its coordinates to image coordinates with the view transform the page
writes on each view (``data-x0``, ``data-y0``, ``data-scale``: screen = (image - x0) * scale),
and compares with the service's own answers, fetched here with httpx. A screenshot of each
state goes to build/viewer-screenshots/ (not committed).
"""

from __future__ import annotations

import importlib.util
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.api.conftest import LiveServer
from tests.viewer.conftest import API_KEY, ROOT

pytestmark = pytest.mark.slow

README_CAMERAS = [
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
    [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 0]],
    [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 1]],
]


def same_line(a: Any, b: Any, tol: float = 1e-9) -> bool:
    """Two homogeneous 3-vectors equal up to a non-zero scale."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(np.cross(a, b))) <= tol * float(np.linalg.norm(a) *
                                                                 np.linalg.norm(b))


def affine(m: Any) -> np.ndarray:
    return np.asarray(m[:2], float) / m[2]


class Viewer:
    """The page, with the requests it made and helpers that speak image coordinates."""

    def __init__(self, page: Any, server: LiveServer, shots: Path) -> None:
        self.page, self.server, self.shots = page, server, shots
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.failed_gets: list[str] = []
        page.on("request", lambda request: self.requests.append(request.url))
        page.on("response", lambda r: self.failed_gets.append(f"{r.status} {r.url}")
                if r.request.method == "GET" and r.status != 200 else None)
        page.on("pageerror", lambda error: self.errors.append(str(error)))
        # The browser logs each 4xx the page gets; those are the problems it shows, not bugs.
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error"
                and not m.text.startswith("Failed to load resource") else None)
        page.goto(server.url + "/viewer")
        page.wait_for_selector("body[data-state=idle]")

    def api(self, route: str, body: Any, key: str | None = None) -> Any:
        headers = {"X-API-Key": key} if key else {}
        answer = httpx.post(self.server.url + route, json=body, headers=headers, timeout=60)
        assert answer.status_code == 200, answer.text
        return answer.json()

    def settled(self, action: Any) -> None:
        """Runs ``action`` and waits until the page has drawn the answers it asked for."""
        done = int(self.page.get_attribute("body", "data-done") or 0)
        action()
        # (a selector, not a predicate: the page's CSP forbids the eval a predicate needs)
        self.page.wait_for_selector(f'body[data-done="{done + 1}"]', timeout=60_000)

    def show(self, data: Any) -> None:
        self.page.fill("#input", data if isinstance(data, str) else json.dumps(data))
        self.settled(lambda: self.page.click("#show"))

    def state(self) -> str:
        return str(self.page.get_attribute("body", "data-state"))

    def transform(self, view: int) -> tuple[float, float, float]:
        svg = self.page.locator(f'svg.view[data-view="{view}"]')
        return tuple(float(svg.get_attribute(a) or "nan")  # type: ignore[return-value]
                     for a in ("data-x0", "data-y0", "data-scale"))

    def to_image(self, view: int, u: float, v: float) -> np.ndarray:
        x0, y0, scale = self.transform(view)
        return np.array([u / scale + x0, v / scale + y0])

    def to_page(self, view: int, xy: Any) -> tuple[float, float]:
        x0, y0, scale = self.transform(view)
        box = self.page.locator(f'svg.view[data-view="{view}"]').bounding_box()
        return box["x"] + (xy[0] - x0) * scale, box["y"] + (xy[1] - y0) * scale

    def click(self, view: int, xy: Any) -> None:
        self.settled(lambda: self.page.mouse.click(*self.to_page(view, xy)))

    def drag(self, view: int, p: Any, q: Any) -> None:
        def action() -> None:
            self.page.mouse.move(*self.to_page(view, p))
            self.page.mouse.down()
            self.page.mouse.move(*self.to_page(view, q), steps=4)
            self.page.mouse.up()
        self.settled(action)

    def attrs(self, selector: str, *names: str) -> list[dict[str, str]]:
        return self.page.eval_on_selector_all(
            selector, "(els, names) => els.map(e => Object.fromEntries("
            "names.map(n => [n, e.getAttribute(n)])))", list(names))

    def line_in_image(self, view: int, element: dict[str, str]) -> tuple[np.ndarray, np.ndarray]:
        return (self.to_image(view, float(element["x1"]), float(element["y1"])),
                self.to_image(view, float(element["x2"]), float(element["y2"])))

    def screenshot(self, name: str) -> None:
        self.page.screenshot(path=str(self.shots / f"{name}.png"), full_page=True)

    def assert_offline(self) -> None:
        outside = [url for url in self.requests if not url.startswith(self.server.url + "/")]
        assert not outside, f"requests left the service: {outside}"
        assert not self.failed_gets, self.failed_gets      # the page and all its assets
        assert not self.errors, self.errors


@pytest.fixture
def viewer(browser: Any, server: LiveServer, screenshots: Path) -> Iterator[Viewer]:
    context = browser.new_context(viewport={"width": 1300, "height": 1000})
    yield Viewer(context.new_page(), server, screenshots)
    context.close()


def test_the_page_loads_everything_from_the_service(viewer: Viewer):
    viewer.show({"cameras": README_CAMERAS})
    assert viewer.state() == "ready"
    assert viewer.page.locator("svg.view").count() == 3
    viewer.assert_offline()
    origin = viewer.server.url + "/"
    assert any(u.endswith("/viewer/static/viewer.js") for u in viewer.requests)
    assert any(u.startswith(origin + "v1/trifocal/from-cameras") for u in viewer.requests)
    viewer.screenshot("1-cameras")


def test_epipoles_are_drawn_where_the_api_puts_them(viewer: Viewer):
    viewer.show({"cameras": README_CAMERAS})
    epipoles = viewer.api("/v1/trifocal/from-cameras", {"cameras": README_CAMERAS})["epipoles"]
    drawn = {e["data-name"]: e for e in viewer.attrs("svg.view .epipole", "data-name", "cx",
                                                       "cy", "data-direction", "class")}
    assert sorted(drawn) == sorted(epipoles) == ["12", "13", "21", "23", "31", "32"]
    finite = 0
    for name, e in epipoles.items():
        view = int(name[0])
        if abs(e[2]) > 1e-12:   # a pixel: the circle sits on it
            finite += 1
            assert "at-infinity" not in drawn[name]["class"]
            at = viewer.to_image(view, float(drawn[name]["cx"]), float(drawn[name]["cy"]))
            np.testing.assert_allclose(at, affine(e), rtol=0, atol=1e-9)
        else:                   # at infinity: an arrow on the border, in its direction
            assert "at-infinity" in drawn[name]["class"]
            direction = [float(v) for v in drawn[name]["data-direction"].split(",")]
            assert same_line([*direction, 0], e)
            assert float(np.dot(direction, e[:2])) > 0
            note = viewer.page.locator(f'svg.view[data-view="{view}"] ~ ul.scene-notes')
            assert f"e{name}" in note.inner_text() and "at infinity" in note.inner_text()
    assert finite == 4   # e13, e23, e31, e32 for these cameras; e12 and e21 at infinity


def test_a_click_draws_the_epipolar_lines_and_a_second_click_the_transfer(viewer: Viewer):
    viewer.show({"cameras": README_CAMERAS})
    viewer.click(1, (0.35, 0.6))
    picked = viewer.attrs('circle.picked[data-view="1"]', "data-at")
    assert len(picked) == 1
    m1 = [float(v) for v in picked[0]["data-at"].split(",")]
    assert np.allclose(m1, (0.35, 0.6), atol=0.01)       # where the mouse went, to a pixel
    lines = {}
    for view in (2, 3):
        F = viewer.api("/v1/fundamental/from-cameras",
                       {"cameras": [README_CAMERAS[0], README_CAMERAS[view - 1]]})["F"]
        expected = np.asarray(F) @ [*m1, 1.0]
        drawn = viewer.attrs(f'line.epipolar[data-from="1"][data-view="{view}"]',
                             "data-line", "x1", "y1", "x2", "y2")
        assert len(drawn) == 1
        equation = [float(v) for v in drawn[0]["data-line"].split(",")]
        assert same_line(equation, expected)
        # and the segment drawn lies on that line, in the view's image coordinates
        for end in viewer.line_in_image(view, drawn[0]):
            assert abs(np.dot(expected, [*end, 1.0])) <= 1e-9 * np.linalg.norm(expected) * (
                1 + np.linalg.norm(end))
        lines[view] = expected
    viewer.screenshot("2-epipolar-lines")

    # A point of view 2 on the epipolar line: the pair transfers into view 3.
    a, b, c = lines[2]
    x2 = -0.3
    viewer.click(2, (x2, -(a * x2 + c) / b))
    m2 = [float(v) for v in viewer.attrs('circle.picked[data-view="2"]', "data-at")[0]
          ["data-at"].split(",")]
    tensor = viewer.api("/v1/trifocal/from-cameras", {"cameras": README_CAMERAS})["tensor"]
    expected = viewer.api("/v1/trifocal/transfer/points", {
        "tensor": tensor, "points_i": [[*m1, 1]], "points_j": [[*m2, 1]]})["points_k"][0]
    epipolar = viewer.api("/v1/epipolar/transfer", {
        "cameras": README_CAMERAS, "points_1": [[*m1, 1]], "points_2": [[*m2, 1]]})
    for route, answer in (("trifocal/transfer/points", expected),
                          ("epipolar/transfer", epipolar["points_3"][0])):
        drawn = viewer.attrs(f'circle.transfer[data-route="{route}"]', "cx", "cy")
        assert len(drawn) == 1, route
        at = viewer.to_image(3, float(drawn[0]["cx"]), float(drawn[0]["cy"]))
        np.testing.assert_allclose(at, affine(answer), atol=1e-9)
    viewer.assert_offline()
    viewer.screenshot("3-point-transfer")


def test_two_lines_transfer_into_the_third_view(viewer: Viewer):
    viewer.show({"cameras": README_CAMERAS})
    viewer.drag(2, (-1.0, -0.6), (0.2, 0.9))
    viewer.drag(3, (-1.0, 0.1), (0.3, 1.1))
    picked = {int(e["data-view"]): [float(v) for v in e["data-line"].split(",")]
              for e in viewer.attrs("line.picked-line", "data-view", "data-line")}
    assert sorted(picked) == [2, 3]
    tensor = viewer.api("/v1/trifocal/from-cameras", {"cameras": README_CAMERAS})["tensor"]
    expected = viewer.api("/v1/trifocal/transfer/lines", {
        "tensor": tensor, "lines_j": [picked[2]], "lines_k": [picked[3]]})["lines_i"][0]
    drawn = viewer.attrs('svg.view[data-view="1"] line.transfer-line', "data-line", "x1", "y1",
                         "x2", "y2")
    assert len(drawn) == 1
    assert same_line([float(v) for v in drawn[0]["data-line"].split(",")], expected)
    for end in viewer.line_in_image(1, drawn[0]):
        assert abs(np.dot(expected, [*end, 1.0])) < 1e-9 * (1 + np.linalg.norm(end))
    viewer.screenshot("4-line-transfer")


def test_the_residual_bars_are_check_s_numbers(viewer: Viewer):
    rng = np.random.default_rng(29)
    tensor = viewer.api("/v1/trifocal/from-cameras", {"cameras": README_CAMERAS})["tensor"]
    tensor = (np.asarray(tensor) + 1e-5 * rng.standard_normal((3, 3, 3))).tolist()
    viewer.page.fill("#tolerance", "1e-6")
    viewer.show({"tensor": tensor})
    check = viewer.api("/v1/trifocal/check", {"tensor": tensor, "tolerance": 1e-6})
    chart = viewer.attrs("#bars-svg", "data-log-min", "data-log-max", "data-top",
                         "data-bottom")[0]
    log_min, log_max, top, bottom = (float(chart[k]) for k in
                                     ("data-log-min", "data-log-max", "data-top", "data-bottom"))
    bars = viewer.attrs("rect.bar", "data-family", "data-index", "data-value", "y", "height",
                        "class")
    assert len(bars) == 42
    shown: dict[str, list[float]] = {}
    for bar in bars:
        value = float(bar["data-value"])
        shown.setdefault(bar["data-family"], []).append(value)
        decade = max(math.log10(value), log_min) if value > 0 else log_min
        # (at the floor, 0 included: a 1 px stub)
        height = max((decade - log_min) / (log_max - log_min) * (bottom - top), 1.0)
        assert float(bar["height"]) == pytest.approx(height, abs=1e-6)
        assert ("ok" in bar["class"].split()) == (value <= 1e-6)
    assert shown == {family: c["residuals"] for family, c in check["constraints"].items()}
    # bars on both sides of the tolerance
    assert {c["satisfied"] for c in check["constraints"].values()} == {True, False}
    for name, key in (("Theorem 4", "theorem4"), ("Theorem 5", "theorem5")):
        box = viewer.page.locator(f'.verdict[data-theorem="{name}"]').inner_text()
        assert check[key]["detail"] in box
        assert ("hypotheses hold ✓" in box) == check[key]["hypotheses_hold"]
    distance = viewer.page.get_attribute("#distance", "data-distance")
    assert float(distance or "nan") == check["distance"]
    viewer.assert_offline()
    viewer.screenshot("5-residuals")


def test_degeneracies_are_said_next_to_what_they_concern(viewer: Viewer):
    # Centres (0,0,0), (-1,0,0), (-2,0,0) on one line: the service says so for the cameras,
    # the tensor's slices fall to rank 1, and epipolar transfer is undefined everywhere.
    cameras = [README_CAMERAS[0], [[1, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0]],
               [[1, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 0]]]
    viewer.show({"cameras": cameras})
    three = viewer.api("/v1/trifocal/from-cameras", {"cameras": cameras})
    check = viewer.api("/v1/trifocal/check", {"tensor": three["tensor"]})
    said = {
        "#input-notes": three["diagnostics"]["degeneracies"],
        "#check-notes": check["diagnostics"]["degeneracies"],
    }
    assert [d["code"] for d in said["#input-notes"]] == ["collinear_centres"]
    assert said["#check-notes"], "the check of this tensor names no degeneracy"
    for where, degeneracies in said.items():
        text = viewer.page.locator(where).text_content() or ""
        for d in degeneracies:
            assert d["name"] in text and d["detail"] in text, (where, d)
    viewer.click(1, (0.3, 0.4))
    viewer.click(2, (-0.5, 0.4))
    epipolar = viewer.api("/v1/epipolar/transfer", {
        "cameras": cameras, "points_1": [[0.3, 0.4, 1]], "points_2": [[-0.5, 0.4, 1]]})
    assert epipolar["points_3"] == [None] and epipolar["degeneracies"] == ["collinear_centres"]
    notes = viewer.page.locator('ul.pick-notes[data-view="3"]').text_content() or ""
    assert "epipolar/transfer: undefined" in notes
    assert epipolar["diagnostics"]["degeneracies"][0]["name"] in notes
    assert viewer.page.locator('circle.transfer[data-route="epipolar/transfer"]').count() == 0
    viewer.assert_offline()
    viewer.screenshot("8-degeneracies")


def _model_house(n_points: int, n_outliers: int) -> dict[str, Any]:
    data = next((p for p in (ROOT.parent / "shared" / "data", Path("/work/shared/data"))
                 if (p / "load.py").is_file()), None)
    if data is None:
        pytest.skip("the shared Model-House data (../shared/data) is not beside the repository")
    spec = importlib.util.spec_from_file_location("shared_data_load", data / "load.py")
    assert spec and spec.loader
    load = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(load)
    _, points, segments = load.load_triplet("Model-House", (0, 1, 2), root=str(data))
    chosen = points[np.random.default_rng(3).choice(len(points), n_points, replace=False)]
    chosen[:n_outliers, 2] += [45.0, -35.0]      # moved in view 3: no longer a triplet
    segments = segments[:8].copy()
    # this one too, 30 px across its (nearly horizontal) direction, nearly along the epipolar
    # lines: judged by the point inliers' cameras, which it did not pull, it is an outlier
    segments[0, 2] += [0.0, 30.0, 0.0, 30.0]
    return {"points": chosen.tolist(), "segments": segments.tolist(),   # gold standard
            "robust": {"threshold": 2.0, "seed": 1},
            "sizes": [[768, 576]] * 3}


def test_an_estimate_shows_its_inliers_and_outliers(viewer: Viewer):
    body = _model_house(24, 4)
    probe = httpx.post(viewer.server.url + "/v1/trifocal/estimate",
                       json={k: v for k, v in body.items() if k != "sizes"}, timeout=120)
    if probe.status_code == 404:
        pytest.skip("pending: POST /v1/trifocal/estimate is not in this build yet "
                    "(branch estimate); the lead merges it before CI")
    assert probe.status_code == 200, probe.text
    estimate = probe.json()
    inliers = estimate["inliers"]["points"]
    assert not all(inliers[:4]) and all(inliers[4:]), inliers   # the data behaves as meant
    line_inliers = estimate["inliers"]["lines"]
    assert not line_inliers[0] and all(line_inliers[1:]), line_inliers
    viewer.show(body)
    for view in (1, 2, 3):
        drawn = viewer.attrs(f'svg.view[data-view="{view}"] circle.corr', "data-index",
                             "data-inlier", "cx", "cy")
        assert len(drawn) == len(inliers)
        for d in drawn:
            index = int(d["data-index"])
            assert (d["data-inlier"] == "true") == inliers[index]
            at = viewer.to_image(view, float(d["cx"]), float(d["cy"]))
            np.testing.assert_allclose(at, body["points"][index][view - 1], atol=1e-9)
    # each point's residual vector in view 3 ends at its transfer from views 1 and 2
    transferred = viewer.api("/v1/trifocal/transfer/points", {
        "tensor": estimate["tensor"], "points_i": [[*p[0], 1] for p in body["points"]],
        "points_j": [[*p[1], 1] for p in body["points"]]})["points_k"]
    vectors = viewer.attrs('svg.view[data-view="3"] line.residual-vector', "data-index", "x1",
                           "y1", "x2", "y2")
    assert len(vectors) == sum(p is not None for p in transferred)
    for vector in vectors:
        start, end = viewer.line_in_image(3, vector)
        index = int(vector["data-index"])
        np.testing.assert_allclose(start, body["points"][index][2], atol=1e-9)
        np.testing.assert_allclose(end, affine(transferred[index]), rtol=1e-9, atol=1e-9)
    for view in (1, 2, 3):
        drawn = viewer.attrs(f'svg.view[data-view="{view}"] line.corr-line', "data-index",
                             "data-inlier", "x1", "y1", "x2", "y2")
        assert [d["data-inlier"] == "true" for d in drawn] == line_inliers
        for d in drawn:
            ends = np.concatenate(viewer.line_in_image(view, d))
            np.testing.assert_allclose(ends, body["segments"][int(d["data-index"])][view - 1],
                                       atol=1e-9)
    colours = viewer.page.eval_on_selector_all(
        "circle.corr", "els => [...new Set(els.map(e => getComputedStyle(e).fill + "
        "'|' + e.dataset.inlier))]")
    assert len(colours) == 2 and len({c.split("|")[0] for c in colours}) == 2, colours
    rows = viewer.attrs("#correspondences tbody tr", "class")
    assert [r["class"] == "inlier" for r in rows] == inliers + line_inliers
    assert float(viewer.page.get_attribute("#rms", "data-rms") or "nan") == estimate["rms"]
    viewer.assert_offline()
    viewer.screenshot("6-estimate")


def test_bad_input_shows_the_service_s_problem(viewer: Viewer):
    cameras = [README_CAMERAS[0], [[1, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0]], README_CAMERAS[2]]
    problem = httpx.post(viewer.server.url + "/v1/trifocal/from-cameras",
                         json={"cameras": cameras, "view": 1}).json()
    viewer.show({"cameras": cameras})
    assert viewer.state() == "problem"
    box = viewer.page.locator("#problem")
    assert box.is_visible()
    text = box.text_content() or ""
    assert problem["title"] in text and problem["detail"] in text and problem["code"] in text
    assert str(problem["status"]) in text
    viewer.screenshot("7-problem")

    viewer.show({"tensor": [[1, 2, 3]]})          # a wrong shape: the service's 422
    assert viewer.state() == "problem" and "422" in box.inner_text()
    viewer.show("{not json")                       # refused by the page itself, in words
    assert viewer.state() == "problem" and "not JSON" in box.inner_text()
    viewer.assert_offline()


def drop_file(viewer: Viewer, name: str, text: str) -> None:
    """Drops a file holding ``text`` on the input box, as a person would from a file manager."""
    transfer = viewer.page.evaluate_handle(
        "([name, text]) => { const t = new DataTransfer();"
        " t.items.add(new File([text], name)); return t; }", [name, text])
    viewer.settled(lambda: viewer.page.dispatch_event("#input", "drop",
                                                      {"dataTransfer": transfer}))


def test_a_dropped_file_is_read(viewer: Viewer):
    drop_file(viewer, "cameras.json", json.dumps({"cameras": README_CAMERAS}))
    assert viewer.state() == "ready"
    assert viewer.page.locator("circle.epipole").count() == 4
    assert json.loads(viewer.page.input_value("#input")) == {"cameras": README_CAMERAS}

    # Rows of six numbers (x1 y1 x2 y2 x3 y3) are point triplets for the estimate route.
    rows = [[10, 20, 11, 21, 12, 22.5], [30, 40, 31, 41, 32, 42]]
    sent: list[Any] = []
    viewer.page.on("request", lambda r: sent.append(r.post_data_json)
                   if r.url.endswith("/v1/trifocal/estimate") else None)
    drop_file(viewer, "matches.txt", "\n".join(" ".join(map(str, r)) for r in rows) + "\n")
    assert sent == [{"points": [[r[0:2], r[2:4], r[4:6]] for r in rows]}]
    # two triplets are too few: the service's own problem says how many it needs
    assert viewer.state() == "problem"
    assert "too_few_correspondences" in (viewer.page.locator("#problem").text_content() or "")


def test_bad_sizes_and_tolerances_are_refused(viewer: Viewer):
    viewer.show({"cameras": README_CAMERAS, "sizes": [[640, 480]]})
    assert viewer.state() == "problem"
    assert "three [width, height] pairs" in viewer.page.locator("#problem").inner_text()
    viewer.page.fill("#tolerance", "small")
    viewer.show({"cameras": README_CAMERAS})
    assert "tolerance is not a number" in viewer.page.locator("#problem").inner_text()
    assert not any("/v1/" in u for u in viewer.requests)     # the page said so itself
    viewer.page.fill("#tolerance", "-1")                     # a number: the service judges it
    viewer.show({"cameras": README_CAMERAS})
    assert viewer.state() == "problem"
    assert "422" in viewer.page.locator("#problem").inner_text()
    assert "tolerance" in viewer.page.locator("#problem").inner_text()


def test_with_an_api_key_the_page_sends_the_one_typed_in(
        browser: Any, locked_server: LiveServer, screenshots: Path):
    context = browser.new_context(viewport={"width": 1300, "height": 1000})
    try:
        viewer = Viewer(context.new_page(), locked_server, screenshots)  # the page is public
        viewer.show({"cameras": README_CAMERAS})
        assert viewer.state() == "problem"
        assert "API key" in viewer.page.locator("#problem").inner_text()
        viewer.page.fill("#key", API_KEY)
        viewer.show({"cameras": README_CAMERAS})
        assert viewer.state() == "ready"
        assert viewer.page.locator("circle.epipole").count() == 4
        viewer.assert_offline()
    finally:
        context.close()
