"""specdepth.depth"""
