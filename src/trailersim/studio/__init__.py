"""``trailersim studio``: a local web application in which a route or a site is dragged in the
browser and the closed-loop run answers each edit (docs/studio.md).

- :mod:`trailersim.studio.scene`: one edit's answer — the page's scenario checked as a file is,
  run, and drawn as bounded plain data;
- :mod:`trailersim.studio.session`: the tabs — a session per tab, bounded in number, each running
  one edit at a time, a newer edit superseding an older one instead of queueing behind it;
- :mod:`trailersim.studio.app`: the Starlette application (the page, its assets, the JSON API);
- ``static/``: the page (HTML and JavaScript; plotly.js is served from the ``plotly`` package).

Starlette and uvicorn are the ``studio`` extra; this package is imported by
``trailersim studio`` only.
"""
