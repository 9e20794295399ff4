// The viewer: reads the input, asks the service for the scene, draws it, and answers the
// points and lines the user places. The geometry is the service's (scene.js).

import { setKey } from "./api.js";
import { renderCheck, renderEstimate, renderInputNotes, showProblem } from "./panels.js";
import { computeScene, pickResults, readInput, readTolerance } from "./scene.js";
import { renderPicks, renderViews } from "./views.js";

const $ = (id) => document.getElementById(id);

const README_CAMERAS = {
  cameras: [
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
    [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 0]],
    [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 1]],
  ],
};
const PROP27_TENSOR = {
  tensor: [[[0, 0, 0], [1, 1, 0], [1, 0, 1]], [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
    [[1, 0, 1], [0, 1, 0], [0, 0, 0]]],
};

// scene: what the input gave and the service computed; picks: what the user placed;
// generation: bumped by each request for answers, so that a late answer is dropped.
let scene = null;
let picks = { points: [], lines: [] };
let generation = 0;

// data-state (idle, busy, ready, problem) and data-done (answers drawn so far) let a test
// wait for the page.
function setState(name, text = "") {
  document.body.dataset.state = name;
  if (name !== "busy") document.body.dataset.done = Number(document.body.dataset.done ?? 0) + 1;
  $("status").textContent = text;
}

async function show() {
  $("problem").hidden = true;
  setState("busy", "computing…");
  picks = { points: [], lines: [] };
  scene = null;                 // nothing of an earlier input stays on the page
  for (const id of ["views", "picks", "input-notes", "bars", "verdicts", "check-notes"]) {
    $(id).replaceChildren();
  }
  $("check-panel").hidden = $("estimate-panel").hidden = true;
  const mine = ++generation;
  try {
    const tolerance = readTolerance($("tolerance").value);
    const computed = await computeScene(readInput($("input").value), tolerance);
    if (mine !== generation) return;
    scene = computed;
    renderInputNotes(scene);
    renderViews(scene, $("views"), addPick);
    renderPicks(scene, picks, { epipolar: [], transfers: [] }, $("picks"));
    renderCheck(scene);
    renderEstimate(scene);
    setState("ready", "");
  } catch (error) {
    if (mine !== generation) return;
    showProblem(error);
    setState("problem", "");
  }
}

async function updatePicks() {
  $("problem").hidden = true;
  setState("busy", "computing…");
  const mine = ++generation;
  try {
    const results = await pickResults(scene, picks);
    if (mine !== generation) return;
    renderPicks(scene, picks, results, $("picks"));
    setState("ready", "");
  } catch (error) {
    if (mine !== generation) return;
    showProblem(error);
    setState("problem", "");
  }
}

// A point or a line placed: each kind keeps at most two, one per view (the one a view had is
// replaced; a third view starts again).
function addPick(pick) {
  const kind = pick.line ? "lines" : "points";
  const kept = picks[kind].filter((p) => p.view !== pick.view);
  picks[kind] = kept.length >= 2 ? [pick] : [...kept, pick];
  updatePicks();
}

function loadExample(example) {
  $("input").value = JSON.stringify(example);
  show();
}

function setUp() {
  $("key").addEventListener("input", (event) => setKey(event.target.value));
  $("show").addEventListener("click", show);
  $("example-cameras").addEventListener("click", () => loadExample(README_CAMERAS));
  $("example-tensor").addEventListener("click", () => loadExample(PROP27_TENSOR));
  const input = $("input");
  input.value ||= JSON.stringify(README_CAMERAS);    // something to show at once
  input.addEventListener("dragover", (event) => event.preventDefault());
  input.addEventListener("drop", async (event) => {
    event.preventDefault();
    const file = event.dataTransfer.files[0];
    if (file) { input.value = await file.text(); show(); }
  });
  setState("idle");
}

setUp();
