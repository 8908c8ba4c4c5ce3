// The course's rerun recordings, playing in its pages, and the η explorer's static slider.
//
// Each <div class="msr-viewer" data-rrd=... data-module=... data-start=...> gets the notebooks' own
// file viewer (file_viewer.js: msr_tutorial.record.FILE_VIEWER_ESM around rerun_notebook's widget.js,
// the pinned rerun's web viewer), handed a small model object where JupyterLab would hand it a
// kernel's: the file's bytes, fetched from this site, and the frame to open at. Everything comes
// from the site itself:
// - the viewer's wasm lies gzipped beside widget.js (17 MB instead of 67 MB) and is unpacked here
//   as it arrives (DecompressionStream), the way a server would have sent it;
// - the viewer asks GitHub for rerun's latest release (an update hint); that request, and any
//   other to another address, is answered here with an empty 204 and never leaves the page.

const realFetch = window.fetch.bind(window);

window.fetch = async (input, init) => {
  const url = new URL(input instanceof Request ? input.url : String(input), document.baseURI);
  if (url.origin !== window.location.origin) {
    console.info(`msr-tutorial: not fetched (the site needs nothing from another address): ${url}`);
    return new Response(null, { status: 204 });
  }
  if (url.pathname.endsWith("/re_viewer_bg.wasm")) {
    const packed = await realFetch(url.href + ".gz", init);
    if (!packed.ok) return packed;
    const body = packed.body.pipeThrough(new DecompressionStream("gzip"));
    return new Response(body, { status: 200, headers: { "Content-Type": "application/wasm" } });
  }
  return realFetch(input, init);
};

function staticModel(state) {
  // What rerun_notebook's widget and the file viewer ask of an anywidget model.
  const handlers = {};
  return {
    get: (name) => state[name],
    set: (name, value) => { state[name] = value; },
    on: (event, handler) => { (handlers[event] ??= []).push(handler); },
    off: () => {},
    send: () => {},  // the kernel's side of the messages: there is none on a page
    save_changes: () => {},
  };
}

async function mountViewer(el) {
  el.classList.add("msr-viewer-loading");
  const response = await realFetch(el.dataset.rrd);
  if (!response.ok) throw new Error(`${el.dataset.rrd}: ${response.status} ${response.statusText}`);
  const bytes = await response.arrayBuffer();
  const viewer = (await import(new URL(el.dataset.module, document.baseURI).href)).default;
  const model = staticModel({
    _width: "auto", _height: Number(el.dataset.height) || 620, width: "auto", height: Number(el.dataset.height) || 620,
    _url: null, _panel_states: {}, _fallback_token: null, _theme: null,
    _rrd: new DataView(bytes), _start_frame: Number(el.dataset.start) || 0,
  });
  await viewer.render({ model, el });
  el.classList.remove("msr-viewer-loading");
}

function mountSlider(el) {
  const srcs = JSON.parse(el.dataset.srcs);
  const etas = JSON.parse(el.dataset.etas);
  const input = el.querySelector("input");
  const output = el.querySelector("output");
  const img = el.querySelector("img");
  for (const src of srcs) new Image().src = src;  // the next steps show at once
  input.addEventListener("input", () => {
    img.src = srcs[Number(input.value)];
    output.textContent = etas[Number(input.value)];
  });
}

for (const el of document.querySelectorAll(".msr-static-slider")) mountSlider(el);
for (const el of document.querySelectorAll(".msr-viewer")) {
  mountViewer(el).catch((err) => {
    el.classList.remove("msr-viewer-loading");
    el.textContent = `The recording could not be shown here (${err}); open it with ` +
      "python -m msr_tutorial replay " + el.dataset.rrd.split("/").pop();
    console.error("msr-tutorial viewer:", err);
  });
}
