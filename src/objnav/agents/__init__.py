"""objnav.agents"""
