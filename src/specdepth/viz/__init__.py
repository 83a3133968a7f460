"""specdepth.viz"""
