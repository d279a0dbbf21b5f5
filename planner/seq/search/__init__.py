"""Time-window-aware local search, one operator a module (as PyVRP's ``search``).

- `insert`: unserved tasks into their cheapest feasible places;
- `replace`: an unserved task takes a served one's place when cheaper;
- `or_opt`, `two_opt`: within a route;
- `relocate`, `swap`, `two_opt_star`: between two routes;
- `driver.descend` runs them in rounds; `state` holds the routes' segments.
"""
