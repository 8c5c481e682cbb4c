"""The plugin machinery: every hook a plugin can implement (`hookspecs`), the registry that loads the
entry points and collects what they register (`registry`), and the machine checks of `foci doctor`."""
