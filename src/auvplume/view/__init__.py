"""The operator's web page for a mission: ``auvplume view`` (see ``cli``).

``state`` turns MOOS mail into page events (no MOOS, no web), ``server`` serves them over a
WebSocket with aiohttp, ``static/`` is the page itself: plain HTML, SVG, canvas and JavaScript,
no build step and nothing fetched from the network.
"""
