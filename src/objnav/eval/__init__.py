"""objnav.eval"""
