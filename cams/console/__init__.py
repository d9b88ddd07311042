"""The operator's console in the browser: the site, the fleet and the work, live, with commands.

``cams console`` (or ``cams run --console``, or ``cams replay RUN --console``) serves
one page from this package (``static/``: plain HTML, CSS and JavaScript, no build
step) and pushes what it shows over a WebSocket: :mod:`.site` is the map drawn once,
:mod:`.board` what changes (robots, tasks, the event log, the clock), :mod:`.server`
the HTTP and WebSocket server with the token that commands need, :mod:`.orders` the
page's commands carried out by :mod:`cams.runtime.commands`, the functions the
``cams`` verbs call, :mod:`.live` the bus side and :mod:`.replay` a recording's.
"""
