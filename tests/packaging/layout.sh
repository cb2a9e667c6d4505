# shellcheck shell=bash
# Checks shared by install_layout.sh and package_test.sh (sourced): that everything a
# deployment needs is under ROOT, and that every path the installed files name (the
# unit's ExecStart=, --config and Documentation=, the sysusers.d file's own path, the man
# pages' FILES and SEE ALSO paths) is where the file it names was installed.
# The caller defines fail() and note().

# check_layout ROOT: finds the installed files under ROOT wherever the prefix put them.
check_layout() {
    local root=$1 unit sysusers bin config mandir
    unit=$(find "$root" -path '*/systemd/system/lidar-focusd.service' -type f | head -n 1)
    sysusers=$(find "$root" -path '*/sysusers.d/lidar-focusd.conf' -type f | head -n 1)
    if [[ -z $unit || -z $sysusers ]]; then
        fail "$root: no unit or no sysusers.d file installed"
        return
    fi

    # ExecStart=<sbindir>/lidar-focusd --config <file>: both installed.
    local exec_line binary
    exec_line=$(sed -n 's/^ExecStart=//p' "$unit")
    binary=${exec_line%% *}
    config=$(sed -n 's/.* --config \([^ ]*\).*/\1/p' <<< "$exec_line")
    [[ -x $root$binary ]] || fail "ExecStart= names $binary, which is not installed"
    [[ -f $root$config ]] || fail "ExecStart= names --config $config, which is not installed"
    # ConfigurationDirectory= means /etc/lidar-focusd, and only that.
    if grep -q '^ConfigurationDirectory=lidar-focusd$' "$unit"; then
        [[ $config == /etc/lidar-focusd/* ]] ||
            fail "ConfigurationDirectory= (/etc/lidar-focusd) set, but the configuration is $config"
    elif [[ $config == /etc/lidar-focusd/* ]]; then
        fail "the configuration is in /etc/lidar-focusd but the unit has no ConfigurationDirectory="
    fi
    local doc
    while read -r doc; do
        [[ -f $root$doc ]] || fail "Documentation= names $doc, which is not installed"
    done < <(grep -o 'file://[^ ]*' "$unit" | sed 's|^file://||')

    # The sysusers.d file names its own installed path.
    local named
    named=$(grep -o '/[^ ]*/sysusers.d/lidar-focusd.conf' "$sysusers" | sort -u)
    [[ -n $named ]] || fail "the sysusers.d file does not name its own path"
    for p in $named; do
        [[ $root$p == "$sysusers" ]] || fail "the sysusers.d file names $p, but is ${sysusers#"$root"}"
    done

    # Every program beside the daemon, with its man page and (lidarctl, lidar-model) its
    # completion.
    bin=$(dirname "$(find "$root" -path '*/bin/lidarctl' -type f | head -n 1)")
    local p
    for p in lidarctl lidar-model lidar-sim-stage lidar-sim-licel; do
        [[ -x $bin/$p ]] || fail "$p is not installed beside lidarctl ($bin)"
    done
    mandir=$(find "$root" -type d -path '*/man/man8' | head -n 1)
    mandir=${mandir%/man8}
    for p in man8/lidar-focusd.8 man1/lidarctl.1 man1/lidar-model.1 man1/lidar-sim-stage.1 \
        man1/lidar-sim-licel.1 man5/lidar-focusd.toml.5; do
        [[ -f $mandir/$p || -f $mandir/$p.gz ]] || fail "man page $p is not installed (in ${mandir#"$root"})"
    done
    for p in lidarctl lidar-model; do
        find "$root" -path "*/bash-completion/completions/$p" -type f | grep -q . ||
            fail "no bash completion for $p"
    done

    # The absolute paths the man pages name (.I /path, and words /x/y in the text) that
    # belong to this install: each must exist. Paths of the running system (/run, /var)
    # and of other packages are not checked.
    local page text path
    for page in "$mandir"/man*/lidar*; do
        # troff source without its escapes (\- is a hyphen, \& nothing, \fB... fonts)
        text=$(zcat -f "$page" | sed -e 's/\\-/-/g' -e 's/\\&//g' -e 's/\\f[BIRP]//g' |
            grep -o '/[A-Za-z0-9_./+-]*' | sed 's/[.,]$//' | sort -u)
        for path in $text; do
            case $path in
                /run/* | /var/* | /dev/* | /sys/* | /proc/* | /tmp/* | /) continue ;;
            esac
            # Only paths of this install's directories: its prefix, /etc, /lib.
            [[ $path == "${binary%/*/lidar-focusd}"/* || $path == /etc/* || $path == /lib/* ]] ||
                continue
            [[ $path == *\** ]] && continue
            [[ -e $root$path ]] || fail "${page#"$root"} names $path, which is not installed"
        done
    done
    note "layout under $root: unit $(basename "$unit") -> $binary --config $config; ok" \
        "if nothing failed above"
}
