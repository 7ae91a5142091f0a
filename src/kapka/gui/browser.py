"""What the GUI asks of the page that viser's prebuilt client has no call for.

viser's client offers no server call to select a tab; its camera turns with the arrow keys
wherever the focus is, also on a slider, whose arrow keys step it; and its text fields lack
the id their labels point at (a label then names no field, for screen readers and browser
tests). One HTML element of viser's holds an image that cannot load; its error handler runs
a script in the page (viser renders the HTML as given: it comes from the trusted server). The
page fixes are installed once per page; each command changes the element's content, which
runs it once.
"""

from __future__ import annotations

import html

import viser

# Debian's Chromium as the GUI's browser tests and playback benchmark start it: headless, as
# root, with no calls home (refused on a closed network), WebGL drawn in software
CHROMIUM = "/usr/bin/chromium"
HEADLESS_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",
)

# arrow keys on a slider step the slider alone: they stop before viser's camera sees them;
# a label's text field gets the id the label points at
PAGE_FIXES = """
if (!window.kapkaFixes) {
  window.kapkaFixes = true;
  document.body.addEventListener("keydown", (event) => {
    if (event.key.startsWith("Arrow") && event.target.closest &&
        event.target.closest("[role=slider]")) event.stopPropagation();
  });
  const label = () => {
    for (const tag of document.querySelectorAll("label[for]")) {
      if (document.getElementById(tag.htmlFor)) continue;
      const row = tag.parentElement && tag.parentElement.parentElement &&
        tag.parentElement.parentElement.parentElement;
      const field = row && row.querySelectorAll("input, textarea");
      if (field && field.length === 1) field[0].id = tag.htmlFor;
    }
  };
  new MutationObserver(label).observe(document.body, {childList: true, subtree: true});
  label();
}
"""


def _tab_script(label: str) -> str:
    # viser's tabs activate on a pointer gesture or on Enter (its keyboard pattern)
    return (
        'for (const tab of document.querySelectorAll("[role=tab]")) '
        f"if (tab.textContent.trim() === {label!r}) "
        'tab.dispatchEvent(new KeyboardEvent("keydown", {key: "Enter", bubbles: true}));'
    )


class Browser:
    """Runs small scripts in every page showing the GUI."""

    def __init__(self, gui: viser.GuiApi):
        self._count = 0
        self._element = gui.add_html(self._html(""))

    def _html(self, command: str) -> str:
        script = html.escape(PAGE_FIXES + command, quote=True)
        # the count makes each command's content new, so that it runs
        hidden = f'src="x:" alt="" style="display:none" data-n="{self._count}"'
        return f'<img {hidden} onerror="{script}">'

    def show_tab(self, label: str) -> None:
        """Bring the tab ``label`` to the front."""
        self._count += 1
        self._element.content = self._html(_tab_script(label))
