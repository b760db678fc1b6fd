/*
 * page.c - the viewer's web page: one HTML file with its script, no
 * framework. Kept as pieces (C99 compilers need take only 4095-character
 * string literals); main.c joins them.
 *
 * The script keeps one request in flight: each input event marks the view
 * dirty (remembering when it happened); when no frame is on its way the
 * current view is requested (half size while the mouse is down or the
 * wheel turns, full size once it stops), shown when decoded, and the next
 * one requested if the view changed meanwhile. window.pvr holds what the
 * browser test reads: frames shown, the latency of each from the first
 * input event it answers to the frame on screen, and the last frame's
 * view and timings.
 */
#include <stddef.h>

const char *const pvrv_page[] = {
    "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>pvr-view</title>\n"
    "<style>\n"
    "body{font:13px system-ui,sans-serif;background:#1d1f21;color:#ddd;margin:12px}\n"
    "#v{display:block;cursor:grab;background:#000;user-select:none;-webkit-user-drag:none}\n"
    "#ui{margin:8px 0;display:flex;flex-wrap:wrap;gap:12px;align-items:center}\n"
    "#tfc{background:#000;border:1px solid #555;cursor:crosshair;display:block;margin:4px 0}\n"
    "#t{font-family:monospace;white-space:pre-wrap;color:#9c9;max-width:760px}#err{color:#f77;font-family:monospace}\n"
    "small{color:#999}\n"
    "</style></head><body>\n"
    "<img id=\"v\" alt=\"the rendered volume\" draggable=\"false\">\n"
    "<div id=\"ui\">\n"
    "<label>preset <select id=\"tf\"></select></label>\n"
    "<label>rate <input id=\"rate\" type=\"range\" min=\"0.25\" max=\"4\" step=\"0.25\" value=\"1\">"
    " <span id=\"ratev\">1</span></label>\n"
    "<label>shading <select id=\"sh\"><option>phong</option><option>gouraud</option><option>none</option>"
    "</select></label>\n"
    "<label><input id=\"bricks\" type=\"checkbox\"> bricks</label>\n"
    "<label>frames <select id=\"fmt\"><option>jpeg</option><option>png</option></select></label>\n"
    "</div>\n"
    "<div><small>opacity ramp: drag a point, click to add one, double-click a point to remove it</small>"
    "<canvas id=\"tfc\" width=\"320\" height=\"90\"></canvas>"
    "<button id=\"reset\">preset's ramp</button></div>\n"
    "<div id=\"t\"></div><div id=\"err\"></div>\n"
    "<p><small>drag to orbit, wheel to zoom</small></p>\n",

    "<script>\n"
    "'use strict';\n"
    "const Q=new URLSearchParams(location.search),tok=Q.get('token');\n"
    "const $=id=>document.getElementById(id),img=$('v'),cv=$('tfc'),cx=cv.getContext('2d');\n"
    "const S={az:+(Q.get('az')||0),el:+(Q.get('el')||0),zoom:+(Q.get('zoom')||1),tf:Q.get('tf')||'',\n"
    "  rate:+(Q.get('rate')||1),shading:Q.get('shading')||'phong',fmt:Q.get('fmt')||'jpeg',ramp:null,moving:false,bricks:Q.get('bricks')==='1'};\n"
    "const P=window.pvr={frames:0,lat:[],state:S,last:null,busy:false,info:null,errors:0};\n"
    "let W=512,H=512,dirty=true,inflight=false,since=null,wheelT=null,pts=[],cols=[],drag=null;\n"
    "function q(o){const p=new URLSearchParams(o);if(tok)p.set('token',tok);return p.toString();}\n"
    "function showErr(e){$('err').textContent=String(e);}\n"
    "function changed(){dirty=true;if(since===null)since=performance.now();P.busy=true;req();}\n"
    "function req(){\n"
    "  if(inflight||!dirty)return;dirty=false;inflight=true;\n"
    "  const half=S.moving,w=half?Math.max(16,W>>1):W,h=half?Math.max(16,H>>1):H;\n"
    "  const o={az:S.az.toFixed(3),el:S.el.toFixed(3),zoom:S.zoom.toFixed(4),tf:S.tf,rate:S.rate,\n"
    "    shading:S.shading,fmt:S.fmt,w:w,h:h,bricks:S.bricks?1:0};\n"
    "  if(S.ramp)o.ramp=S.ramp.map(v=>v.toFixed(4)).join(',');\n"
    "  const t0=since===null?performance.now():since;since=null;let view=null,timing=null;\n"
    "  fetch('/render?'+q(o)).then(r=>{if(!r.ok)return r.text().then(t=>{throw new Error(r.status+': '+t);});\n"
    "    view=r.headers.get('X-Pvr-View');timing=r.headers.get('X-Pvr-Timing');return r.blob();})\n"
    "  .then(b=>{const u=URL.createObjectURL(b),old=img.src;img.onload=()=>{\n"
    "      if(old.startsWith('blob:'))URL.revokeObjectURL(old);\n"
    "      requestAnimationFrame(()=>{P.lat.push(performance.now()-t0);P.frames++;\n"
    "        P.last={view:JSON.parse(view),timing:JSON.parse(timing),half:half};stats();showErr('');\n"
    "        inflight=false;if(!dirty)P.busy=false;req();});};\n"
    "    img.onerror=()=>{inflight=false;P.errors++;showErr('a frame did not decode');};img.src=u;})\n"
    "  .catch(e=>{inflight=false;P.errors++;P.busy=false;showErr(e.message);});\n"
    "}\n"
    "function stats(){const t=P.last.timing,v=P.last.view,l=P.lat[P.lat.length-1];\n"
    "  $('t').textContent=`frame ${P.frames}: ${v.w}x${v.h} ${v.fmt}, ${t.ranks} rank(s)  `+\n"
    "    `update ${t.update.toFixed(1)} ms  render ${t.render.toFixed(1)} ms  composite ${t.composite.toFixed(1)} ms  `+\n"
    "    `gather ${t.gather.toFixed(1)} ms  encode ${t.encode.toFixed(1)} ms  | event to screen ${l.toFixed(0)} ms`;}\n",

    "img.addEventListener('mousedown',e=>{e.preventDefault();drag={x:e.clientX,y:e.clientY};S.moving=true;\n"
    "  img.style.cursor='grabbing';});\n"
    "window.addEventListener('mousemove',e=>{if(!drag)return;const dx=e.clientX-drag.x,dy=e.clientY-drag.y;\n"
    "  drag={x:e.clientX,y:e.clientY};S.az-=dx*0.5;S.el=Math.max(-90,Math.min(90,S.el+dy*0.5));changed();});\n"
    "window.addEventListener('mouseup',()=>{if(!drag)return;drag=null;S.moving=false;img.style.cursor='grab';changed();});\n"
    "img.addEventListener('wheel',e=>{e.preventDefault();S.zoom=Math.max(0.05,Math.min(20,S.zoom*Math.exp(-e.deltaY*0.001)));\n"
    "  S.moving=true;clearTimeout(wheelT);wheelT=setTimeout(()=>{S.moving=false;changed();},200);changed();},{passive:false});\n"
    "$('tf').addEventListener('change',e=>{S.tf=e.target.value;S.ramp=null;loadTf();changed();});\n"
    "$('rate').addEventListener('input',e=>{S.rate=+e.target.value;$('ratev').textContent=S.rate;changed();});\n"
    "$('sh').addEventListener('change',e=>{S.shading=e.target.value;changed();});\n"
    "$('fmt').addEventListener('change',e=>{S.fmt=e.target.value;changed();});\n"
    "$('bricks').addEventListener('change',e=>{S.bricks=e.target.checked;changed();});\n"
    "$('reset').addEventListener('click',()=>{S.ramp=null;loadTf();changed();});\n"
    "function draw(){const w=cv.width,h=cv.height;cx.clearRect(0,0,w,h);\n"
    "  const g=cx.createLinearGradient(0,0,w,0);for(const c of cols)g.addColorStop(c[0],\n"
    "    `rgb(${c[1]*255|0},${c[2]*255|0},${c[3]*255|0})`);cx.fillStyle=g;cx.globalAlpha=0.35;cx.fillRect(0,0,w,h);\n"
    "  cx.globalAlpha=1;cx.strokeStyle='#fff';cx.beginPath();\n"
    "  pts.forEach((p,i)=>{const x=p[0]*w,y=h-p[1]*(h-8)-4;i?cx.lineTo(x,y):cx.moveTo(x,y);});cx.stroke();\n"
    "  cx.fillStyle='#fc4';for(const p of pts){cx.beginPath();cx.arc(p[0]*w,h-p[1]*(h-8)-4,4,0,7);cx.fill();}}\n"
    "function ramp(){pts.sort((a,b)=>a[0]-b[0]);S.ramp=[].concat(...pts);draw();changed();}\n"
    "function at(e){const r=cv.getBoundingClientRect();return[Math.max(0,Math.min(1,(e.clientX-r.left)/r.width)),\n"
    "  Math.max(0,Math.min(1,(r.bottom-e.clientY-4)/(r.height-8)))];}\n"
    "function near(p){let k=-1,d=1e9;pts.forEach((q,i)=>{const dd=Math.hypot((q[0]-p[0])*cv.width,(q[1]-p[1])*cv.height);\n"
    "  if(dd<d){d=dd;k=i;}});return d<9?k:-1;}\n"
    "let cdrag=-1;cv.addEventListener('mousedown',e=>{const p=at(e),k=near(p);\n"
    "  if(k>=0)cdrag=k;else if(pts.length<32){pts.push(p);cdrag=pts.length-1;ramp();}});\n"
    "cv.addEventListener('mousemove',e=>{if(cdrag<0)return;pts[cdrag]=at(e);S.ramp=[].concat(...pts);draw();changed();});\n"
    "window.addEventListener('mouseup',()=>{if(cdrag>=0){cdrag=-1;ramp();}});\n"
    "cv.addEventListener('dblclick',e=>{const k=near(at(e));if(k>=0&&pts.length>2){pts.splice(k,1);ramp();}});\n",

    "function loadTf(){return fetch('/tf?'+q({name:S.tf})).then(r=>r.ok?r.json():r.text().then(t=>{throw new Error(t);}))\n"
    "  .then(j=>{pts=j.alpha;cols=j.colors;draw();}).catch(e=>showErr(e.message));}\n"
    "fetch('/info?'+q({})).then(r=>r.ok?r.json():r.text().then(t=>{throw new Error(r.status+': '+t);})).then(j=>{\n"
    "  P.info=j;W=j.width;H=j.height;img.style.width=W+'px';img.style.height=H+'px';\n"
    "  for(const k of ['az','el','zoom'])if(!Q.has(k))S[k]=j[k];\n"
    "  if(!S.tf)S.tf=j.tf;for(const n of j.presets){const o=document.createElement('option');o.textContent=n;\n"
    "    if(n===S.tf)o.selected=true;$('tf').appendChild(o);}\n"
    "  $('bricks').checked=S.bricks;$('sh').value=S.shading;$('fmt').value=S.fmt;$('rate').value=S.rate;$('ratev').textContent=S.rate;\n"
    "  document.title='pvr-view: '+j.volume;loadTf();changed();}).catch(e=>showErr(e.message));\n"
    "</script></body></html>\n",
    NULL};
