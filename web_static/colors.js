// Agent colours: Okabe-Ito's colour-blind-safe set first, then darker hues that stay apart from
// them and from the highlight colours (collision red, off-track black dashes, fallback amber ring
// are also shapes, so nothing is told by colour alone).
export const AGENT_COLORS = [
  "#0072B2", // blue
  "#D55E00", // vermillion
  "#009E73", // bluish green
  "#CC79A7", // reddish purple
  "#E69F00", // orange
  "#56B4E9", // sky blue
  "#6A3D9A", // purple
  "#8C510A", // brown
  "#404040", // dark grey
  "#66A61E", // yellow-green
];

export const HIGHLIGHT = {
  collision: "#E41A1C",
  offtrack: "#111111",
  fallback: "#F0B400",
  start: "#8B5A2B",   // brown, as rapid sim --svg draws it
  finish: "#D4A017",  // gold
};

export function agentColor(index) {
  return AGENT_COLORS[index % AGENT_COLORS.length];
}
