"""objnav.perception"""
