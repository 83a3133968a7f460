"""specdepth.synthetic"""
