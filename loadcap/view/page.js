// loadcap's motion page: builds the scene in MeshCat's viewer (three.js) from the JSON of
// loadcap.view.scene, then animates it.  URL hooks for tests and links:
//   ?t=0.3        show the node nearest to 0.3 s      ?frame=12   show node 12
//   ?traj=before  the starting trajectory             ?play=1     start playing
//   ?speed=0.25   playback speed (x real time)        ?loop=0     stop at the end
//   ?pane=640x480 a 3-D pane of that size (CSS px) whatever the window
// State for a headless browser: <body data-state="ready" data-frame data-time
// data-trajectory data-frames-shown data-errors data-rendered data-payload-screen="x,y">;
// errors are also shown in #loadcap-errors and the title (see the first script of the page).
(function () {
  "use strict";
  const report = window.loadcapReport;
  const scene = JSON.parse(document.getElementById("loadcap-scene").textContent);
  const THREE = MeshCat.THREE;
  const params = new URLSearchParams(window.location.search);
  const body = document.body;
  const pane = document.getElementById("loadcap-pane");
  const fixed = /^(\d+)x(\d+)$/.exec(params.get("pane") || "");
  if (fixed) {
    // a pane of a set size (CSS px), the same whatever the window: for screenshots
    pane.style.right = "auto";
    pane.style.bottom = "auto";
    pane.style.width = fixed[1] + "px";
    pane.style.height = fixed[2] + "px";
  }
  const viewer = new MeshCat.Viewer(pane);
  // MeshCat sizes its canvas to the window's height; loadcap's pane is the page's right part
  const setPaneSize = viewer.set_3d_pane_size.bind(viewer);
  viewer.set_3d_pane_size = function (w, h) {
    setPaneSize(w === undefined ? pane.offsetWidth : w, h === undefined ? pane.offsetHeight : h);
  };
  viewer.set_3d_pane_size();
  const ROBOT = ["loadcap", "robot"];

  function bytesOf(base64) {
    const text = atob(base64);
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  }

  function hex(c) {
    return (Math.round(c[0] * 255) << 16) | (Math.round(c[1] * 255) << 8) | Math.round(c[2] * 255);
  }

  function material(colour) {
    const alpha = colour.length > 3 ? colour[3] : 1;
    return new THREE.MeshLambertMaterial({
      color: hex(colour), opacity: alpha, transparent: alpha < 1,
    });
  }

  function place(object, matrix) {
    new THREE.Matrix4().fromArray(matrix).decompose(
      object.position, object.quaternion, object.scale);
  }

  function meshJson(v, uuid) {
    // MeshCat's loaders read the file: DAE with its own materials, STL and OBJ coloured here
    const scale = new THREE.Matrix4().makeScale(v.scale[0], v.scale[1], v.scale[2]);
    const matrix = new THREE.Matrix4().fromArray(v.matrix).multiply(scale).toArray();
    const json = { metadata: { version: 4.5, type: "Object" }, geometries: [], materials: [] };
    const data = v.format === "stl" ? bytesOf(v.data) : v.data;
    if (v.format === "dae") {
      json.object = {
        uuid: uuid, type: "_meshfile_object", format: "dae", data: data, resources: {},
        matrix: matrix,
      };
    } else {
      json.geometries.push({ uuid: uuid + "-g", type: "_meshfile_geometry", format: v.format, data: data });
      json.materials.push({ uuid: uuid + "-m", type: "MeshLambertMaterial", color: hex(v.colour) });
      json.object = {
        uuid: uuid, type: "Mesh", geometry: uuid + "-g", material: uuid + "-m", matrix: matrix,
      };
    }
    return json;
  }

  function shape(v) {
    let geometry;
    if (v.kind === "box") {
      geometry = new THREE.BoxGeometry(v.size[0], v.size[1], v.size[2]);
    } else if (v.kind === "cylinder") {
      geometry = new THREE.CylinderGeometry(v.size[0], v.size[0], v.size[1], 32);
      geometry.rotateX(Math.PI / 2); // three.js cylinders stand along y; the URDF's along z
    } else {
      geometry = new THREE.SphereGeometry(v.size[0], 32, 16);
    }
    const mesh = new THREE.Mesh(geometry, material(v.colour));
    place(mesh, v.matrix);
    return mesh;
  }

  function buildRobot() {
    scene.visuals.forEach(function (v, i) {
      const path = ROBOT.concat(["link" + v.link, "visual" + i]);
      if (v.kind === "mesh") {
        viewer.handle_command({
          type: "set_object", path: "/" + path.join("/"), object: meshJson(v, "loadcap-visual-" + i),
        });
        if (v.format !== "dae") {
          // STL facet normals are often zeros: shade from the triangles instead
          const node = viewer.scene_tree.find(path.concat(["<object>"])).object;
          if (node.geometry) node.geometry.computeVertexNormals();
        }
      } else {
        viewer.set_object(path, shape(v));
      }
    });
  }

  function tube(points, radius, colour, opacity) {
    const curve = new THREE.CatmullRomCurve3(points.map((p) => new THREE.Vector3(p[0], p[1], p[2])));
    const geometry = new THREE.TubeGeometry(curve, Math.max(2 * points.length, 16), radius, 8, false);
    const mat = new THREE.MeshLambertMaterial({ color: colour, opacity: opacity, transparent: opacity < 1 });
    return new THREE.Mesh(geometry, mat);
  }

  const COLOURS = { after: 0x1f77b4, before: 0x7f7f7f };
  const names = Object.keys(scene.trajectories);
  const size = Math.max(0.3, Math.hypot(...scene.camera.target.map((x, i) => x - scene.camera.position[i])) / 2.4);

  function buildPaths() {
    for (const name of names) {
      const path = scene.trajectories[name].path;
      const group = new THREE.Group();
      group.add(tube(path, 0.012 * size, COLOURS[name], name === "after" ? 1 : 0.6));
      const ends = [[path[0], 0x222222], [path[path.length - 1], 0xd62728]];
      for (const [p, colour] of ends) {
        const ball = new THREE.Mesh(new THREE.SphereGeometry(0.03 * size, 16, 8), material([
          ((colour >> 16) & 255) / 255, ((colour >> 8) & 255) / 255, (colour & 255) / 255, 1]));
        ball.position.set(p[0], p[1], p[2]);
        group.add(ball);
      }
      viewer.set_object(["loadcap", "paths", name], group);
    }
  }

  function buildPayload() {
    const p = scene.payload;
    const geometry = p.kind === "box"
      ? new THREE.BoxGeometry(p.size[0], p.size[1], p.size[2])
      : new THREE.SphereGeometry(p.size[0], 24, 12);
    const mesh = new THREE.Mesh(geometry, material([0.85, 0.65, 0.13, 1]));
    place(mesh, p.matrix);
    viewer.set_object(["loadcap", "payload", "body"], mesh);
  }

  function aimCamera() {
    // the default camera sits in MeshCat's "rotated" frame (y up): world (x, y, z) -> (x, z, -y)
    const local = (p) => [p[0], p[2], -p[1]];
    const pos = local(scene.camera.position);
    const target = local(scene.camera.target);
    viewer.camera.position.set(pos[0], pos[1], pos[2]);
    viewer.controls.target.set(target[0], target[1], target[2]);
    viewer.controls.update();
    viewer.set_dirty();
  }

  // ------------------------------------------------------------------ controls and state
  const ui = {
    play: document.getElementById("loadcap-play"),
    slider: document.getElementById("loadcap-slider"),
    time: document.getElementById("loadcap-time"),
    speed: document.getElementById("loadcap-speed"),
    choice: document.getElementById("loadcap-trajectory"),
    bars: document.getElementById("loadcap-bars"),
    payload: document.getElementById("loadcap-payload"),
  };
  const state = { name: "after", frame: 0, playing: false, clock: 0, last: null, shown: new Set() };
  const loop = params.get("loop") !== "0";

  function buildBars() {
    ui.bars.textContent = "";
    scene.joints.forEach(function (joint, i) {
      const row = document.createElement("div");
      row.className = "loadcap-bar-row";
      row.innerHTML = '<span class="loadcap-bar-name"></span><span class="loadcap-bar">' +
        '<span class="loadcap-bar-fill"></span><span class="loadcap-bar-limit"></span></span>' +
        '<span class="loadcap-bar-value"></span>';
      row.querySelector(".loadcap-bar-name").textContent = joint;
      row.dataset.joint = i;
      ui.bars.appendChild(row);
    });
  }

  function colourOfUse(u) {
    return u >= 0.995 ? "#d62728" : u >= 0.9 ? "#ff7f0e" : "#2ca02c";
  }

  function showBars(use) {
    const rows = ui.bars.querySelectorAll(".loadcap-bar-row");
    rows.forEach(function (row, i) {
      const fill = row.querySelector(".loadcap-bar-fill");
      const value = row.querySelector(".loadcap-bar-value");
      if (use === null) {
        fill.style.width = "0";
        value.textContent = "n/a";
        row.dataset.use = "";
        return;
      }
      const u = use[i];
      fill.style.width = (100 * Math.min(Math.max(u, 0), 1.1) / 1.1) + "%";
      fill.style.background = colourOfUse(u);
      value.textContent = u.toFixed(3);
      row.dataset.use = String(u);
    });
  }

  function show(frame) {
    const traj = scene.trajectories[state.name];
    const k = Math.max(0, Math.min(traj.t.length - 1, frame));
    state.frame = k;
    traj.links[k].forEach((m, l) => viewer.set_transform(ROBOT.concat(["link" + l]), m));
    viewer.set_transform(["loadcap", "payload"], traj.payload[k]);
    ui.slider.value = k;
    ui.time.textContent = traj.t[k].toFixed(3) + " s / " + traj.t[traj.t.length - 1].toFixed(3) + " s";
    showBars(traj.use === null ? null : traj.use[k]);
    state.shown.add(state.name + ":" + k);
    body.dataset.frame = k;
    body.dataset.time = traj.t[k];
    body.dataset.framesShown = state.shown.size;
    viewer.set_dirty();
  }

  function frameAt(seconds) {
    // the last node at or before `seconds` (the motion is drawn at its nodes)
    const t = scene.trajectories[state.name].t;
    let k = 0;
    while (k + 1 < t.length && t[k + 1] <= seconds + 1e-9) k++;
    return k;
  }

  function nearest(seconds) {
    const t = scene.trajectories[state.name].t;
    let best = 0;
    t.forEach((x, k) => { if (Math.abs(x - seconds) < Math.abs(t[best] - seconds)) best = k; });
    return best;
  }

  function choose(name) {
    state.name = name;
    const traj = scene.trajectories[name];
    ui.slider.max = traj.t.length - 1;
    ui.choice.value = name;
    ui.payload.textContent = traj.payload_kg === null ? "payload n/a"
      : "payload " + traj.payload_kg.toFixed(3) + " kg";
    body.dataset.trajectory = name;
    for (const other of names) {
      viewer.set_property(["loadcap", "paths", other], "visible", other === name || other === "after");
    }
    show(Math.min(state.frame, traj.t.length - 1));
  }

  function setPlaying(on) {
    state.playing = on;
    state.last = null;
    ui.play.textContent = on ? "Pause" : "Play";
    body.dataset.playing = on ? "1" : "0";
    if (on) {
      const t = scene.trajectories[state.name].t;
      if (state.frame >= t.length - 1) state.frame = 0;
      state.clock = t[state.frame] - t[0];
      requestAnimationFrame(tick);
    }
  }

  function tick(now) {
    if (!state.playing) return;
    const t = scene.trajectories[state.name].t;
    const duration = t[t.length - 1] - t[0];
    if (state.last !== null) state.clock += ((now - state.last) / 1000) * parseFloat(ui.speed.value);
    state.last = now;
    if (state.clock > duration) {
      if (!loop) {
        show(t.length - 1);
        setPlaying(false);
        return;
      }
      state.clock = state.clock % duration;
    }
    show(frameAt(t[0] + state.clock));
    requestAnimationFrame(tick);
  }

  function recordScreen() {
    // where the payload frame is on the screen (CSS px of the page), for a headless check
    // that the pixels change where the robot moves
    // (MeshCat turns its whole scene to three.js's y-up: ask the payload's node where it is)
    const v = new THREE.Vector3();
    viewer.scene.updateMatrixWorld(true);
    viewer.scene_tree.find(["loadcap", "payload"]).object.getWorldPosition(v);
    v.project(viewer.camera);
    const box = viewer.renderer.domElement.getBoundingClientRect();
    const x = box.left + ((v.x + 1) / 2) * box.width;
    const y = box.top + ((1 - v.y) / 2) * box.height;
    body.dataset.payloadScreen = x.toFixed(1) + "," + y.toFixed(1);
    body.dataset.rendered = String(state.name + ":" + state.frame);
  }

  function start() {
    const render = viewer.render.bind(viewer);
    viewer.render = function () {
      render();
      recordScreen();
    };
    document.getElementById("loadcap-title").textContent = scene.title;
    document.getElementById("loadcap-status").textContent = scene.message;
    buildRobot();
    buildPaths();
    buildPayload();
    aimCamera();
    buildBars();
    ui.choice.textContent = "";
    for (const name of names) {
      const option = document.createElement("option");
      option.value = name;
      option.textContent = scene.trajectories[name].label;
      ui.choice.appendChild(option);
    }
    ui.choice.disabled = names.length < 2;
    ui.choice.addEventListener("change", () => choose(ui.choice.value));
    ui.slider.addEventListener("input", () => { setPlaying(false); show(parseInt(ui.slider.value, 10)); });
    ui.play.addEventListener("click", () => setPlaying(!state.playing));
    const speed = params.get("speed");
    if (speed !== null) {
      const option = document.createElement("option");
      option.value = speed;
      option.textContent = speed + "x";
      ui.speed.appendChild(option);
      ui.speed.value = speed;
    }
    const wanted = params.get("traj");
    choose(wanted !== null && scene.trajectories[wanted] ? wanted : "after");
    if (params.get("frame") !== null) show(parseInt(params.get("frame"), 10));
    else if (params.get("t") !== null) show(nearest(parseFloat(params.get("t"))));
    else show(0);
    body.dataset.state = "ready";
    if (params.get("play") === "1") setPlaying(true);
  }

  try {
    start();
  } catch (err) {
    report("loadcap page: " + (err && err.stack ? err.stack : err));
  }
})();
