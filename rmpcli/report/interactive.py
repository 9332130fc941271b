"""The report's interactive views: plotly figures drawn by the plotly.js bundle that is embedded
once in ``index.html`` (no network, no server: the file opens by double-click), and the small
script that animates the robot view (a time slider, a play button, a rollout selector).
"""

from __future__ import annotations

import html
import json
from typing import Any

#: the arm's colour in the 3-D view (the headless-Chromium test looks for its pixels)
ARM_RGB = (230, 85, 13)


def plotly_bundle() -> str:
    """The plotly.js bundle (the installed plotly package's own copy), as a <script> element.

    Why plotly: its offline bundle is one script that draws WebGL 3-D scenes, zooms 2-D plots and needs
    nothing else; viser's embeddable recordings need its client build served beside the file. A report
    embeds the bundle once (its size and the report's: docs/benchmarks/performance.md)."""
    from plotly.offline import get_plotlyjs

    return f"<script>{get_plotlyjs()}</script>"


def figure_html(fig: Any, div_id: str, height: int = 520) -> str:
    """A plotly figure drawn into a <div> (the bundle must be on the page)."""
    spec = fig.to_json()
    return (f"<div id='{div_id}' class='plot' style='height:{height}px'></div>"
            f"<script>(function(){{var f={spec};Plotly.newPlot('{div_id}',f.data,f.layout,"
            "{responsive:true,displaylogo:false});})();</script>")


def _num(x: Any, digits: int = 4) -> Any:
    """Round nested lists of floats for a compact JSON (``digits`` decimals: 0.1 mm in m)."""
    if isinstance(x, float):
        return None if x != x else round(x, digits)
    if isinstance(x, (list, tuple)):
        return [_num(v, digits) for v in x]
    if isinstance(x, dict):
        return {k: _num(v, digits) for k, v in x.items()}
    return x


_PLAYER_JS = """
(function(){
var D=__DATA__, div='__DIV__', root=document.getElementById(div+'_ctl');
var sel=root.querySelector('select'), sl=root.querySelector('input'), btn=root.querySelector('button'),
    lab=root.querySelector('span'), timer=null;
function seg(frames,f){var xs=[],ys=[],zs=[],s=frames[f];for(var i=0;i<s.length;i++){
  if(s[i]===null){xs.push(null);ys.push(null);zs.push(null);}else{xs.push(s[i][0]);ys.push(s[i][1]);zs.push(s[i][2]);}}
  return [xs,ys,zs];}
function draw(){
  var r=D.rollouts[+sel.value], f=Math.min(+sl.value, r.t.length-1), upd={x:[],y:[],z:[]}, idx=[];
  var a=seg(r.arm,f); upd.x.push(a[0]);upd.y.push(a[1]);upd.z.push(a[2]);idx.push(D.trace.arm);
  var p=seg(r.points,f); upd.x.push(p[0]);upd.y.push(p[1]);upd.z.push(p[2]);idx.push(D.trace.points);
  var q=seg(r.push,f); upd.x.push(q[0]);upd.y.push(q[1]);upd.z.push(q[2]);idx.push(D.trace.push);
  for(var k=0;k<r.paths.length;k++){upd.x.push(r.paths[k][0]);upd.y.push(r.paths[k][1]);upd.z.push(r.paths[k][2]);
    idx.push(D.trace.paths[k]);}
  for(var k=0;k<r.demos.length;k++){upd.x.push(r.demos[k][0]);upd.y.push(r.demos[k][1]);upd.z.push(r.demos[k][2]);
    idx.push(D.trace.demos[k]);}
  for(var k=0;k<r.goals.length;k++){upd.x.push([r.goals[k][f][0]]);upd.y.push([r.goals[k][f][1]]);
    upd.z.push([r.goals[k][f][2]]);idx.push(D.trace.goals[k]);}
  for(var k=0;k<r.objects.length;k++){var v=r.objects[k][Math.min(f,r.objects[k].length-1)];
    upd.x.push(v?v[0]:[]);upd.y.push(v?v[1]:[]);upd.z.push(v?v[2]:[]);idx.push(D.trace.objects[k]);}
  Plotly.restyle(div,upd,idx);
  lab.textContent='t = '+r.t[f].toFixed(2)+' s'+(r.note[f]?'  '+r.note[f]:'');
  root.setAttribute('data-frame',String(f));
}
sel.addEventListener('change',function(){sl.max=D.rollouts[+sel.value].t.length-1;draw();});
sl.addEventListener('input',draw);
btn.addEventListener('click',function(){
  if(timer){clearInterval(timer);timer=null;btn.textContent='play';return;}
  btn.textContent='pause';
  timer=setInterval(function(){var n=D.rollouts[+sel.value].t.length;
    if(+sl.value>=n-1){clearInterval(timer);timer=null;btn.textContent='play';return;}
    sl.value=+sl.value+1;draw();},60);});
sl.max=D.rollouts[0].t.length-1; draw();
})();
"""


def player_html(div_id: str, data: dict, names: list[str]) -> str:
    """The controls under a 3-D view: rollout selector, play button, time slider, and the script
    that restyles the figure's animated traces (``data``: see :func:`rmpcli.report.scene3d.robot_view`)."""
    options = "".join(f"<option value='{i}'>{html.escape(n)}</option>" for i, n in enumerate(names))
    script = _PLAYER_JS.replace("__DATA__", json.dumps(_num(data), separators=(",", ":"))).replace("__DIV__", div_id)
    return (f"<div id='{div_id}_ctl' class='player'><select aria-label='rollout'>{options}</select> "
            "<button type='button'>play</button> <input type='range' min='0' max='0' value='0' step='1' "
            "aria-label='time' style='width:55%'> <span></span></div>"
            f"<script>{script}</script>")
